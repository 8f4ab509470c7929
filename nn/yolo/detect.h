// Detect(nc, ch): the YOLOv8 head (spec section 1.3 and 3).
//   c2 = max(16, ch[0] / 4, 4 * reg_max), c3 = max(ch[0], min(nc, 100))
//   cv2[i] = Sequential(Conv(ch_i, c2, 3), Conv(c2, c2, 3), Conv2d(c2, 4 * reg_max, 1, bias))  box branch
//   cv3[i] = Sequential(Conv(ch_i, c3, 3), Conv(c3, c3, 3), Conv2d(c3, nc, 1, bias))           class branch
//   map_i  = concat[cv2[i](x_i), cv3[i](x_i)]  ->  [B, 4 * reg_max + nc, H_i, W_i]
//   dfl    = Conv2d(reg_max, 1, 1) with the fixed weight 0..reg_max-1, never trained
// Training mode returns the three maps. Eval mode also decodes them into
//   y = concat[xywh * stride (4 rows), sigmoid(cls) (nc rows)]   [B, 4 + nc, A]
// where each side's distance (l, t, r, b) is the DFL expectation
// sum_k k softmax_k over its 16 bins, in grid units, and
// xy = anchor + (r - l, b - t) / 2, wh = l + r, t + b (dist2bbox).
//
// No hand-written backward: conv2d, batch_norm2d, silu, concat, reshape,
// split, softmax, mul, sum, narrow, add/sub, sigmoid on the tape. Checked by
// tests/nn/modules_grad_test.cpp (train and eval mode).
#pragma once

#include <memory>
#include <vector>

#include "nn/conv.h"

namespace auxft::nn {

// DFL: holds the fixed expectation weight as "conv.weight" [1, reg_max, 1, 1].
// forward: box [B, 4 * reg_max, A] -> distances [B, 4, A].
class DFL : public UnaryModule {
 public:
  explicit DFL(int64_t reg_max = 16);

  std::shared_ptr<Conv2d> conv;
  int64_t reg_max;

 private:
  Tensor forward_impl(const Tensor& box) override;
};

struct DetectOutput {
  std::vector<Tensor> maps;  // raw per-level maps (always)
  Tensor y;                  // decoded [B, 4 + nc, A] (eval mode only)
};

// forward(xs): the per-level maps, and y in eval mode.
class Detect : public ForwardModule<DetectOutput(const std::vector<Tensor>&)> {
 public:
  using Output = DetectOutput;
  Detect(int64_t nc, const std::vector<int64_t>& ch, Generator* gen = nullptr);

  // Decodes raw maps into y with the tape (used by forward in eval mode).
  Tensor decode(const std::vector<Tensor>& maps);
  // ultralytics' bias_init: box biases 1.0, class biases ln(5 / nc / (640 / s)^2).
  void bias_init();
  // The per-level maps as frozen nodes (the decode is the runtime's, from
  // nc, reg_max and stride; the DFL emits nothing).
  std::vector<int> emit(frozen::Builder& b, const std::vector<int>& xs) const;

  int64_t nc, reg_max = 16, no;
  std::vector<double> stride{8.0, 16.0, 32.0};  // fixed for the P3-P5 layout (ultralytics probes it)
  std::shared_ptr<ModuleList> cv2, cv3;
  std::shared_ptr<DFL> dfl;

 private:
  std::vector<std::shared_ptr<Sequential>> box_, cls_;
  // Anchor cache, rebuilt when the level shapes or the dtype change.
  std::vector<std::array<int64_t, 2>> anchor_hw_;
  Tensor anchor_points_, anchor_strides_;  // [1, 2, A], [1, 1, A]

  Output forward_impl(const std::vector<Tensor>& xs) override;
};

}  // namespace auxft::nn
