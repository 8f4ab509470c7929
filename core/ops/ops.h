// The differentiable ops of the engine: the public API that nn/, train/ and
// export/ build on. One primitive per entry of core/ops/ops.def; each is
// implemented (kernels, forward and backward side by side) in the file that
// ops.def names.
//
// Common contract:
//  - Inputs may be non-contiguous views; outputs are fresh contiguous tensors
//    unless the op is documented as a view (permute, reshape, narrow, expand).
//  - Floating inputs of one op share a dtype (f32 or f64); a mismatch, or a
//    bad shape, throws std::invalid_argument "<op>: ..." naming the shapes.
//  - When grad mode is on and an input requires grad, the op records a Node
//    (core/autograd/tape.h) so gradients flow back to it.
#pragma once

#include <array>
#include <limits>
#include <optional>
#include <vector>

#include "core/tensor.h"

namespace auxft {

// ---- elementwise, binary, broadcasting (numpy rules: align trailing dims,
// size-1 dims stretch) ------------------------------------------ binary.cpp
Tensor add(const Tensor& a, const Tensor& b);
Tensor sub(const Tensor& a, const Tensor& b);
Tensor mul(const Tensor& a, const Tensor& b);
Tensor div(const Tensor& a, const Tensor& b);
Shape broadcast_shapes(const char* op, const Shape& a, const Shape& b);
// Elementwise min / max of two tensors (broadcasting); ties go to a. minmax.cpp
Tensor minimum(const Tensor& a, const Tensor& b);
Tensor maximum(const Tensor& a, const Tensor& b);

// ---- elementwise, unary ------------------------------------------ unary.cpp
Tensor neg(const Tensor& x);
Tensor add_scalar(const Tensor& x, double s);
Tensor mul_scalar(const Tensor& x, double s);
Tensor pow(const Tensor& x, double p);  // x^p; for non-integer p, x must be > 0
Tensor exp(const Tensor& x);
Tensor log(const Tensor& x);
Tensor sqrt(const Tensor& x);
Tensor abs(const Tensor& x);   // d|x|/dx = sign(x), 0 at 0 (as torch)
// Clamp to [lo, hi]; either bound may be +-inf. Gradient passes where lo <= x <= hi (as torch).
Tensor clamp(const Tensor& x, double lo = -std::numeric_limits<double>::infinity(),
             double hi = std::numeric_limits<double>::infinity());
Tensor tanh(const Tensor& x);
Tensor atan(const Tensor& x);  // atan.cpp

// ---- activations ---------------------------------------------- activation.cpp
Tensor sigmoid(const Tensor& x);
Tensor silu(const Tensor& x);
Tensor relu(const Tensor& x);
Tensor gelu(const Tensor& x);  // exact (erf) form

// ---- along a dim -------------------------------------------------------
Tensor softmax(const Tensor& x, int64_t dim);       // softmax.cpp
Tensor log_softmax(const Tensor& x, int64_t dim);   // softmax.cpp
// Reductions over the given dims (empty = all dims). reduce.cpp
Tensor sum(const Tensor& x, const std::vector<int64_t>& dims = {}, bool keepdim = false);
Tensor mean(const Tensor& x, const std::vector<int64_t>& dims = {}, bool keepdim = false);
// Max over one dim; the gradient goes to the first maximal element (as torch).
Tensor max(const Tensor& x, int64_t dim, bool keepdim = false);
// Index of the max over one dim, as an i64 tensor (no grad).
Tensor argmax(const Tensor& x, int64_t dim, bool keepdim = false);

// ---- linear algebra ---------------------------------------------- matmul.cpp
// a [..., M, K] x b [..., K, N] -> [..., M, N]. Batch dims broadcast; 1-D
// operands are not promoted (use reshape).
Tensor matmul(const Tensor& a, const Tensor& b);

// ---- convolution -------------------------------------------------- conv2d.cpp
struct Conv2dParams {
  std::array<int64_t, 2> stride{1, 1};
  std::array<int64_t, 2> padding{0, 0};
};
// x (N,C,H,W), weight (OC,C,KH,KW), bias (OC) or undefined -> (N,OC,OH,OW),
// OH = (H + 2*PH - KH) / SH + 1. groups = 1, dilation = 1.
Tensor conv2d(const Tensor& x, const Tensor& weight, const Tensor& bias,
              const Conv2dParams& params = {});

// ---- normalisation ----------------------------------------------------------
// x (N,C,H,W); weight, bias (C). training: normalise with the batch statistics
// (biased variance) and update running_mean/var in place (unbiased variance,
// r = (1-momentum)*r + momentum*batch), as torch. eval: use running stats.
// running_* may be undefined in training (no update).   batch_norm2d.cpp
Tensor batch_norm2d(const Tensor& x, const Tensor& weight, const Tensor& bias,
                    const Tensor& running_mean, const Tensor& running_var, bool training,
                    double momentum, double eps);
// silu(batch_norm2d(x, ...)) in one op (same arguments, statistics, running-stat
// update and rounding; the BN output is never stored). batch_norm_silu.cpp
Tensor batch_norm_silu(const Tensor& x, const Tensor& weight, const Tensor& bias,
                       const Tensor& running_mean, const Tensor& running_var, bool training,
                       double momentum, double eps);
// Over the last dim, x (..., D), weight/bias (D) (either may be undefined). layer_norm.cpp
Tensor layer_norm(const Tensor& x, const Tensor& weight, const Tensor& bias, double eps);

// ---- pooling and resampling -------------------------------------------------
struct Pool2dParams {
  std::array<int64_t, 2> kernel{2, 2};
  std::array<int64_t, 2> stride{2, 2};
  std::array<int64_t, 2> padding{0, 0};
};
// Padding is -inf (as torch); ties send the gradient to the first max in the window.
Tensor max_pool2d(const Tensor& x, const Pool2dParams& params);  // max_pool2d.cpp
// Nearest, integer scale factor (YOLOv8's nn.Upsample(scale_factor=2)). upsample_nearest2d.cpp
Tensor upsample_nearest2d(const Tensor& x, int64_t scale);

enum class InterpMode { area, bilinear, bicubic };
// x (N,C,H,W) -> (N,C,OH,OW), with torch.nn.functional.interpolate's
// definitions: area = adaptive_avg_pool2d; bilinear/bicubic (A = -0.75) with
// align_corners true or false (ignored for area). interpolate_*.cpp
Tensor interpolate(const Tensor& x, std::array<int64_t, 2> size, InterpMode mode,
                   bool align_corners = false);
Tensor interpolate_area(const Tensor& x, std::array<int64_t, 2> size);
Tensor interpolate_bilinear(const Tensor& x, std::array<int64_t, 2> size, bool align_corners);
Tensor interpolate_bicubic(const Tensor& x, std::array<int64_t, 2> size, bool align_corners);

// ---- shape and indexing -----------------------------------------------------
Tensor concat(const std::vector<Tensor>& xs, int64_t dim);                        // concat.cpp
std::vector<Tensor> split(const Tensor& x, const std::vector<int64_t>& sizes, int64_t dim);  // split.cpp
std::vector<Tensor> chunk(const Tensor& x, int64_t chunks, int64_t dim);          // split.cpp
// Views (share storage with x).                                                    view_ops.cpp
Tensor permute(const Tensor& x, const std::vector<int64_t>& dims);
Tensor transpose(const Tensor& x, int64_t d0, int64_t d1);
// A view when x is contiguous, else a copy; one dim may be -1.
Tensor reshape(const Tensor& x, const Shape& shape);
Tensor flatten(const Tensor& x, int64_t start_dim = 0, int64_t end_dim = -1);
Tensor narrow(const Tensor& x, int64_t dim, int64_t start, int64_t length);
// Size-1 dims stretched to shape (a view with stride 0). -1 keeps a dim.
Tensor expand(const Tensor& x, const Shape& shape);
Tensor contiguous(const Tensor& x);  // x itself when already contiguous
Tensor unsqueeze(const Tensor& x, int64_t dim);
Tensor squeeze(const Tensor& x, int64_t dim);
// index: i64 tensor. index_select picks whole slices along dim (1-D index);
// gather follows torch.gather (index has x's rank; out has index's shape). index.cpp
Tensor index_select(const Tensor& x, int64_t dim, const Tensor& index);
Tensor gather(const Tensor& x, int64_t dim, const Tensor& index);

// ---- losses ------------------------------------------------------- losses.cpp
enum class Reduction { none, mean, sum };
Tensor l1_loss(const Tensor& pred, const Tensor& target, Reduction r = Reduction::mean);
Tensor mse_loss(const Tensor& pred, const Tensor& target, Reduction r = Reduction::mean);
// Numerically stable: max(x,0) - x*t + log(1 + exp(-|x|)). target gets no gradient.
Tensor bce_with_logits(const Tensor& logits, const Tensor& target, Reduction r = Reduction::mean);
// -sum_c target_c * log_softmax(logits)_c along dim, then reduced over the rest
// (mean = average over the non-class elements, as torch). target gets no gradient.
Tensor cross_entropy_soft(const Tensor& logits, const Tensor& target, int64_t dim = 1,
                          Reduction r = Reduction::mean);

// ---- conveniences (composites, no backward of their own) -------------------
inline Tensor operator+(const Tensor& a, const Tensor& b) { return add(a, b); }
inline Tensor operator-(const Tensor& a, const Tensor& b) { return sub(a, b); }
inline Tensor operator*(const Tensor& a, const Tensor& b) { return mul(a, b); }
inline Tensor operator/(const Tensor& a, const Tensor& b) { return div(a, b); }
inline Tensor operator-(const Tensor& a) { return neg(a); }
inline Tensor operator+(const Tensor& a, double s) { return add_scalar(a, s); }
inline Tensor operator-(const Tensor& a, double s) { return add_scalar(a, -s); }
inline Tensor operator*(const Tensor& a, double s) { return mul_scalar(a, s); }
inline Tensor operator/(const Tensor& a, double s) { return mul_scalar(a, 1.0 / s); }
inline Tensor square(const Tensor& x) { return mul(x, x); }

}  // namespace auxft
