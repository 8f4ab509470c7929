// interpolate_bicubic: F.interpolate(x, size, mode="bicubic", align_corners)
// as torch 1.13 defines it (upsample_bicubic2d, UpSample.h), no antialias.
// Per axis, for output index d:
//
//   align_corners=True:  src = d * (In - 1) / (Out - 1)      (src = 0 when Out == 1)
//   align_corners=False: src = (d + 0.5) * In / Out - 0.5    (NOT clamped at 0)
//   i = floor(src), t = src - i
//   taps i-1, i, i+1, i+2, each index clamped to [0, In-1] (edge replicate),
//   weights (Keys cubic convolution, A = -0.75):
//     w0 = c2(t + 1), w1 = c1(t), w2 = c1(1 - t), w3 = c2(2 - t)
//     c1(z) = ((A + 2) z - (A + 3)) z^2 + 1          |z| <= 1
//     c2(z) = ((A z - 5A) z + 8A) z - 4A              1 < |z| < 2
//   out[d] = sum_j w_j x[clamp(i - 1 + j)]
//
// The weights sum to 1 and can be negative, so the result can overshoot the
// input range. 2-D: rows then columns (separable), as torch.
//   x: dinp[r_a(oh), c_b(ow)] += w_a(oh) * w_b(ow) * dout[oh, ow]  (clamped taps
//      that coincide add up)
// Saves: the two tables only. Shapes: x (N,C,H,W) -> (N,C,OH,OW).
// Kernels and autograd glue: interpolate_separable.cpp.
#include <algorithm>
#include <cmath>
#include <string>

#include "core/ops/interpolate_separable.h"
#include "core/ops/ops.h"

namespace auxft {
namespace interp {
namespace {

constexpr double kCubicA = -0.75;  // torch's (and OpenCV's) choice

double cubic1(double z) { return ((kCubicA + 2.0) * z - (kCubicA + 3.0)) * z * z + 1.0; }
double cubic2(double z) { return ((kCubicA * z - 5.0 * kCubicA) * z + 8.0 * kCubicA) * z - 4.0 * kCubicA; }

}  // namespace

AxisTable cubic_table(int64_t in, int64_t out, bool align_corners, std::optional<double> scale) {
  AxisTable t = AxisTable::zeros(in, out, 4, 4);
  const double step = source_step(in, out, align_corners, scale);
  for (int64_t d = 0; d < out; ++d) {
    const double src = align_corners ? step * static_cast<double>(d)
                                     : step * (static_cast<double>(d) + 0.5) - 0.5;
    const double fl = std::floor(src);
    const int64_t i = static_cast<int64_t>(fl);
    const double f = src - fl;
    const double w[4] = {cubic2(f + 1.0), cubic1(f), cubic1(1.0 - f), cubic2(2.0 - f)};
    for (int64_t j = 0; j < 4; ++j) {
      t.index[4 * d + j] = std::clamp<int64_t>(i - 1 + j, 0, in - 1);
      t.weight[4 * d + j] = w[j];
    }
  }
  return t;
}

Tensor interpolate_bicubic_scale_factor(const Tensor& x, std::array<double, 2> scale_factor,
                                        bool align_corners) {
  const char* op = op_name(OpId::InterpolateBicubic);
  if (x.defined() && x.dim() == 4 && (!(scale_factor[0] > 0.0) || !(scale_factor[1] > 0.0)))
    shape_error(op, "scale_factor must be positive, got [" + std::to_string(scale_factor[0]) + ", " +
                        std::to_string(scale_factor[1]) + "] for x " + shape_str(x.shape()));
  // torch's compute_output_size: floor(in * s) in double.
  std::array<int64_t, 2> size{0, 0};
  if (x.defined() && x.dim() == 4)
    for (int k = 0; k < 2; ++k)
      size[k] = static_cast<int64_t>(std::floor(static_cast<double>(x.size(2 + k)) * scale_factor[k]));
  check_interpolate_args(op, x, size);
  return resample_separable(OpId::InterpolateBicubic, x,
                            cubic_table(x.size(2), size[0], align_corners, scale_factor[0]),
                            cubic_table(x.size(3), size[1], align_corners, scale_factor[1]));
}

}  // namespace interp

Tensor interpolate_bicubic(const Tensor& x, std::array<int64_t, 2> size, bool align_corners) {
  const char* op = op_name(OpId::InterpolateBicubic);
  interp::check_interpolate_args(op, x, size);
  return interp::resample_separable(OpId::InterpolateBicubic, x,
                                    interp::cubic_table(x.size(2), size[0], align_corners),
                                    interp::cubic_table(x.size(3), size[1], align_corners));
}

}  // namespace auxft
