// BatchNorm folding (yolov8.md §10): every ultralytics Conv block P
// (P.conv.weight without bias, P.bn.{weight, bias, running_mean, running_var})
// becomes one biased convolution
//   W' = W * gamma / sqrt(var + eps),   b' = beta - gamma * mean / sqrt(var + eps)
// stored as P.conv.weight / P.conv.bias; P.bn.* (and num_batches_tracked)
// disappear. Other tensors pass through unchanged. Computed in float64 and
// rounded to float32 once. eps = 1e-3 (ultralytics' BatchNorm2d).
//
// The inputs are checked even though export loads them into the model first
// (defense in depth): P.conv.weight must be [oc, ...] with oc >= 1 and each
// BatchNorm tensor [oc]; anything else throws std::runtime_error naming the
// tensor and its shape, instead of reading out of bounds.
#pragma once

#include <map>
#include <string>

#include "nn/module.h"

namespace auxft::exporting {

nn::NamedTensors fold_batchnorm(const nn::NamedTensors& state, double eps = 1e-3);

// The names and shapes fold_batchnorm would return for a state dict with
// these names and shapes (nothing is computed; values are not read).
std::map<std::string, Shape> folded_shapes(const nn::NamedTensors& state);

}  // namespace auxft::exporting
