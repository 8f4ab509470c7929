// The frozen inference model: YOLOv8 with every BatchNorm folded into its
// convolution, plus the Translator convolutions that produce R1, as a flat
// list of nodes over numbered values, run by a small interpreter.
//
// The runtime records no tape (it runs under NoGradGuard and holds no
// parameters that require grad), drops each activation right after its last
// use (liveness computed once when the graph is built), so the caching
// allocator hands the same blocks back for the next image: activation memory
// is reused between images instead of growing.
//
// Node list, in the order of the YOLOv8 layer table (nn/yolo/yolov8.h):
// conv (+bias, SiLU / ReLU / none), maxpool 5/1/2, upsample x2, concat and
// channel slices on dim 1, add, and the Translator's resample to the grid.
// The Detect maps are decoded by nn::decode_raw_maps (DFL, anchors, strides).
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/ops/ops.h"
#include "nn/module.h"
#include "nn/translator.h"

namespace auxft::exporting {

enum class NodeOp { conv, maxpool, upsample, concat, slice, add, resample };
enum class Act { none, silu, relu };

struct Node {
  NodeOp op = NodeOp::conv;
  std::vector<int> in;
  int out = -1;
  std::string name;      // the state-dict prefix ("model.2.cv1") or a description
  // conv
  Tensor weight, bias;   // bias may be undefined (the Translator's)
  int64_t stride = 1, pad = 0;
  Act act = Act::none;
  // maxpool kernel, upsample scale
  int64_t k = 0;
  // slice: channels [c0, c0 + len)
  int64_t c0 = 0, len = 0;
  // resample to the grid
  InterpMode mode = InterpMode::area;
  bool align_corners = false;
};

struct FrozenGraph {
  std::vector<Node> nodes;
  int num_values = 0;
  int input = 0;                   // value 0: the image [1, 3, H, W]
  std::array<int, 3> feats{};      // P3, P4, P5
  std::array<int, 3> maps{};       // raw Detect maps
  int r1 = -1;                     // Translator R1, or -1
  int64_t nc = 0, reg_max = 16, oracle_patch = 14;
  std::vector<double> strides{8, 16, 32};
  std::vector<int> last_use;       // per value: index of the last node reading it (-1: output)
  int64_t num_parameters() const;
};

// Builds the graph from a state dict whose Conv blocks are already folded
// (fold_batchnorm): "model.*" YOLOv8 tensors (scale and repeats read from
// the shapes) and optional Translator "fmap*" tensors. Throws
// std::runtime_error naming a missing tensor.
FrozenGraph build_frozen_graph(const nn::NamedTensors& folded, int64_t nc, nn::ResampleRule resample,
                               int64_t oracle_patch = 14);

struct FrozenOutput {
  Tensor y;                  // [1, 4 + nc, A] decoded (xywh pixels, class probabilities)
  std::vector<Tensor> maps;  // raw Detect maps
  std::vector<Tensor> feats; // P3, P4, P5
  Tensor r1;                 // [1, 384, H/patch, W/patch] or undefined
};

class FrozenModel {
 public:
  explicit FrozenModel(FrozenGraph g) : g_(std::move(g)) {}
  // x [1, 3, H, W] float32, H and W multiples of 32. with_r1: also run the
  // Translator (when the graph has one).
  FrozenOutput run(const Tensor& x, bool with_r1 = true);
  const FrozenGraph& graph() const { return g_; }

 private:
  FrozenGraph g_;
  std::vector<Tensor> values_;  // reused slot table
};

}  // namespace auxft::exporting
