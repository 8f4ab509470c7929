// ONNX export of the frozen model (yolov8.md §10): a standard ONNX graph
// (IR 7, opset 13), written with a small protobuf encoder of our own (no
// ONNX / protobuf library needed).
//
//   input   images  float32 [1, 3, H, W]   RGB in [0, 1], letterboxed
//   output  output0 float32 [1, 4 + nc, A] cx, cy, w, h (input pixels), class scores
//   output  r1      float32 [1, 384, H/14, W/14]   the Translator's R1 (when present)
//   outputs p3, p4, p5 float32 [1, C, H/s, W/s]    the neck maps (strides 8, 16, 32)
//
// Inside the graph, as ultralytics exports it: Conv (BN folded) + Sigmoid*Mul
// (SiLU), Slice (the C2f split), Concat, MaxPool, Resize (nearest, x2), Add;
// Detect: Reshape + Concat over the levels, the DFL (Reshape, Transpose,
// Softmax over the 16 bins, a 1x1 Conv with weights 0..15), the anchor
// decode against constant anchors, the stride multiplication and the class
// Sigmoid. The anchors are constants of the exported size (dynamic = False).
// The Translator's resampling (area, bilinear / bicubic with align_corners)
// is linear and separable: each level is two MatMuls with constant
// (in, out) matrices, computed here by running our interpolate kernels on
// identity inputs, so the graph reproduces them exactly.
#pragma once

#include <map>
#include <string>

#include "export/frozen_model.h"

namespace auxft::exporting {

// The names of the P3, P4, P5 outputs.
inline constexpr const char* kOnnxFeatureOutputs[3] = {"p3", "p4", "p5"};

// Writes the graph for a fixed input size H x W (multiples of 32).
void write_onnx(const std::string& path, const FrozenGraph& g, int64_t H, int64_t W,
                const std::map<std::string, std::string>& metadata);

}  // namespace auxft::exporting
