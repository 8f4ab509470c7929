// YOLOv8 detection model (ultralytics DetectionModel with yolov8.yaml), for
// every scale and any class count. The 23 layers are children "model.0" ...
// "model.22", so state-dict keys are ultralytics' ("model.0.conv.weight",
// "model.22.cv3.2.2.bias", ...).
//
// Layer table (yaml channels before scaling; spec section 1.2):
//   0 Conv 64 k3 s2   1 Conv 128 k3 s2   2 C2f 128 x3 shortcut
//   3 Conv 256 k3 s2  4 C2f 256 x6 sc    5 Conv 512 k3 s2   6 C2f 512 x6 sc
//   7 Conv 1024 k3 s2 8 C2f 1024 x3 sc   9 SPPF 1024 k5
//  10 Upsample  11 Concat[-1, 6]  12 C2f 512 x3
//  13 Upsample  14 Concat[-1, 4]  15 C2f 256 x3  (P3)
//  16 Conv 256 k3 s2  17 Concat[-1, 12]  18 C2f 512 x3  (P4)
//  19 Conv 512 k3 s2  20 Concat[-1, 9]   21 C2f 1024 x3 (P5)
//  22 Detect(nc) on [15, 18, 21]
// Scaling: repeats n -> max(round(n * depth), 1) for n > 1; channels
// c -> ceil(min(c, max_channels) * width / 8) * 8.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "nn/layers.h"
#include "nn/yolo/c2f.h"
#include "nn/yolo/detect.h"
#include "nn/yolo/sppf.h"

namespace auxft::nn {

struct YoloV8Scale {
  char letter;
  double depth, width;
  int64_t max_channels;
};
// n (0.33, 0.25, 1024), s (0.33, 0.50, 1024), m (0.67, 0.75, 768),
// l (1.00, 1.00, 512), x (1.00, 1.25, 512). Throws for other letters.
YoloV8Scale yolov8_scale(char letter);
int64_t yolov8_channels(int64_t c, const YoloV8Scale& s);  // width rule
int64_t yolov8_repeats(int64_t n, const YoloV8Scale& s);   // depth rule
// The scale whose stem (model.0) has this many output channels (16, 32, 48,
// 64, 80 for n, s, m, l, x); 0 when none has.
char yolov8_scale_for_stem(int64_t channels);

struct YoloV8Options {
  char scale = 'n';
  int64_t nc = 80;
  uint64_t seed = 0;
  // false: allocate only (for counting, or before loading weights).
  bool init = true;
};

struct YoloV8Output {
  std::vector<Tensor> feats;  // neck outputs P3, P4, P5 (layers 15, 18, 21)
  std::vector<Tensor> maps;   // raw Detect maps [B, 64 + nc, H_l, W_l]
  Tensor y;                   // eval mode: decoded [B, 4 + nc, A]
};

// The frozen-graph values (nn/frozen/graph.h) of the same outputs.
struct YoloV8Values {
  std::vector<int> feats;  // P3, P4, P5
  std::vector<int> maps;   // raw Detect maps
};

// forward(x): x [B, 3, H, W], H and W multiples of 32, RGB in [0, 1].
class YoloV8 : public ForwardModule<YoloV8Output(const Tensor&)> {
 public:
  explicit YoloV8(const YoloV8Options& opt = {});

  const YoloV8Options& options() const { return opt_; }
  int64_t nc() const { return opt_.nc; }
  std::string arch() const { return std::string("yolov8") + opt_.scale; }
  Detect& detect() const { return *l22_; }
  std::vector<int64_t> feature_channels() const;  // P3, P4, P5 widths
  // The same layers as forward, as frozen nodes reading the image value x.
  YoloV8Values emit(frozen::Builder& b, int x) const;

 private:
  YoloV8Options opt_;
  std::shared_ptr<ModuleList> model_;
  std::shared_ptr<Conv> l0_, l1_, l3_, l5_, l7_, l16_, l19_;
  std::shared_ptr<C2f> l2_, l4_, l6_, l8_, l12_, l15_, l18_, l21_;
  std::shared_ptr<SPPF> l9_;
  std::shared_ptr<Upsample> l10_, l13_;
  std::shared_ptr<Concat> l11_, l14_, l17_, l20_;
  std::shared_ptr<Detect> l22_;

  YoloV8Output forward_impl(const Tensor& x) override;
};

}  // namespace auxft::nn
