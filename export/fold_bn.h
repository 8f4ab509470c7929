// BatchNorm folding (yolov8.md §10): every ultralytics Conv block P
// (P.conv.weight without bias, P.bn.{weight, bias, running_mean, running_var})
// becomes one biased convolution
//   W' = W * gamma / sqrt(var + eps),   b' = beta - gamma * mean / sqrt(var + eps)
// stored as P.conv.weight / P.conv.bias; P.bn.* (and num_batches_tracked)
// disappear. Other tensors pass through unchanged. Computed in float64 and
// rounded to float32 once. eps = 1e-3 (ultralytics' BatchNorm2d).
#pragma once

#include "nn/module.h"

namespace auxft::exporting {

nn::NamedTensors fold_batchnorm(const nn::NamedTensors& state, double eps = 1e-3);

}  // namespace auxft::exporting
