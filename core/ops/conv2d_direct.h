// conv2d as a direct convolution (conv2d_direct.cpp), used by conv2d.cpp:
// the forward of every conv that is not 1x1 stride 1 without padding (those
// are a plain GEMM on the image), and the input gradient of stride-1 convs
// (itself a stride-1 conv of dout). Internal to core/ops.
#pragma once

#include <cstdint>

#include "core/kernels/im2col.h"

namespace auxft {

// out (N,OC,OH,OW) = conv(x (N,C,H,W), w (OC, C*KH*KW)) + b (OC, or null).
template <typename T>
void conv2d_forward_direct(T* out, const T* x, const T* w, const T* b, int64_t N, int64_t OC, const ConvGeom& g);

// Whether conv2d_backward_input_direct handles g: stride 1, padding < kernel, not 1x1.
bool conv2d_input_grad_is_direct(const ConvGeom& g);

// dx (N,C,H,W) += the input gradient of the conv g for dout (N,OC,OH,OW), w (OC,C,KH,KW).
template <typename T>
void conv2d_backward_input_direct(T* dx, const T* dout, const T* w, int64_t N, int64_t OC, const ConvGeom& g);

}  // namespace auxft
