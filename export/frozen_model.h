// The frozen inference model: YOLOv8 with every BatchNorm folded into its
// convolution, plus the Translator convolutions that produce R1, as the
// frozen graph (nn/frozen/graph.h) that the modules emit themselves
// (nn/frozen/freeze.h), run by a small interpreter.
//
// The runtime records no tape (it runs under NoGradGuard and holds no
// parameters that require grad), drops each activation right after its last
// use (liveness computed once when the graph is built), so the caching
// allocator hands the same blocks back for the next image: activation memory
// is reused between images instead of growing.
//
// The Detect maps are decoded by nn::decode_raw_maps (DFL, anchors, strides).
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "nn/frozen/graph.h"
#include "nn/module.h"
#include "nn/translator.h"

namespace auxft::exporting {

using FrozenGraph = nn::frozen::Graph;
using Node = nn::frozen::Node;
using Act = nn::frozen::Act;

// Builds the graph from a state dict whose Conv blocks are already folded
// (fold_batchnorm): "model.*" YOLOv8 tensors and optional Translator "fmap*"
// tensors. The scale is the one whose stem width model.0.conv.weight has and
// the Translator variant is read from the fmap* kernels; the modules of that
// shape (shape-only) then emit the graph. Throws std::runtime_error naming a
// missing or wrong-shaped tensor.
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
  // What the graph reports as data (no node needs scanning).
  int64_t nc() const { return g_.nc; }
  std::array<int64_t, 3> feature_channels() const { return g_.feature_channels; }  // P3, P4, P5
  bool has_translator() const { return g_.has_translator(); }
  int64_t r1_channels() const { return g_.r1_channels; }  // 0 without a Translator
  int64_t num_parameters(bool with_translator = true) const { return g_.num_parameters(with_translator); }

 private:
  FrozenGraph g_;
  std::vector<Tensor> values_;  // reused slot table
};

}  // namespace auxft::exporting
