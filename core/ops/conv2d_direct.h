// conv2d forward as a direct convolution (conv2d_direct.cpp), used by
// conv2d.cpp for every conv that is not 1x1 stride 1 without padding (those
// are a plain GEMM on the image). Internal to core/ops.
#pragma once

#include <cstdint>

#include "core/kernels/im2col.h"

namespace auxft {

// out (N,OC,OH,OW) = conv(x (N,C,H,W), w (OC, C*KH*KW)) + b (OC, or null).
template <typename T>
void conv2d_forward_direct(T* out, const T* x, const T* w, const T* b, int64_t N, int64_t OC, const ConvGeom& g);

}  // namespace auxft
