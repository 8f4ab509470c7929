// The frozen inference graph: YOLOv8 with every BatchNorm folded into its
// convolution, plus the Translator that produces R1, as a flat list of nodes
// over numbered values. It is data only: the modules in nn/ write it (each
// module's emit() beside its forward, through nn/frozen/builder.h), the
// interpreter (export/frozen_model.h) and the ONNX writer
// (export/onnx_writer.h) read it.
//
// Each node kind is its own small struct holding only its own parameters
// (STYLE.md R10); a node is one of them (std::variant) plus its wiring.
// Value 0 is the image [1, 3, H, W]; node i writes value `out`.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <variant>
#include <vector>

#include "core/tensor.h"
#include "nn/translator.h"

namespace auxft::nn::frozen {

enum class Act { none, silu, relu };

// conv2d(x, weight, bias) then the activation; bias may be undefined (the Translator's).
struct Conv {
  Tensor weight, bias;
  int64_t stride = 1, pad = 0;
  Act act = Act::none;
};
// max_pool2d, kernel k, stride 1, padding k / 2 (SPPF).
struct MaxPool {
  int64_t k = 5;
};
// upsample_nearest2d by an integer factor.
struct Upsample {
  int64_t scale = 2;
};
// Concatenation of every input along the channels.
struct Concat {};
// Channels [c0, c0 + len) of the input (the C2f split).
struct Slice {
  int64_t c0 = 0, len = 0;
};
// Elementwise sum of the two inputs.
struct Add {};
// The Translator's spatial differential of one level to the R1 grid
// (input size / Graph::oracle_patch): the mode comes from
// nn::resampling_for(rule, level, in size, grid size), as in the eager forward.
struct Resample {
  ResampleRule rule = ResampleRule::reference;
  int level = 0;
};

using Op = std::variant<Conv, MaxPool, Upsample, Concat, Slice, Add, Resample>;

// "conv", "maxpool", "upsample", "concat", "slice", "add", "resample".
const char* op_name(const Op& op);

struct Node {
  Op op;
  std::vector<int> in;
  int out = -1;
  std::string name;  // the module path ("model.2.cv1", "fmap3") or the path and a label ("model.2.split0")
};

struct Graph {
  std::vector<Node> nodes;
  int num_values = 0;
  int input = 0;                   // value 0: the image [1, 3, H, W]
  std::array<int, 3> feats{};      // P3, P4, P5
  std::array<int, 3> maps{};       // raw Detect maps
  int r1 = -1;                     // Translator R1, or -1
  size_t detector_nodes = 0;       // nodes [0, detector_nodes) are YOLOv8's, the rest the Translator's
  int64_t nc = 0, reg_max = 16, oracle_patch = 14;
  std::vector<double> strides{8, 16, 32};
  std::array<int64_t, 3> feature_channels{};  // widths of P3, P4, P5
  int64_t r1_channels = 0;         // R1's channels (the oracle's dimension), 0 without a Translator
  std::vector<int> last_use;       // per value: the last node reading it; nodes.size(): an output, -1: unread

  bool has_translator() const { return r1 >= 0; }
  // Weights and biases of the detector, plus the Translator's when with_translator.
  int64_t num_parameters(bool with_translator = true) const;
};

}  // namespace auxft::nn::frozen
