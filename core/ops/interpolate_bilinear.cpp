// interpolate_bilinear: F.interpolate(x, size, mode="bilinear", align_corners)
// as torch 1.13 defines it (UpSample.h, compute_source_index_and_lambda), no
// antialias. Per axis, for output index d:
//
//   align_corners=True:  src = d * (In - 1) / (Out - 1)      (src = 0 when Out == 1)
//   align_corners=False: src = max((d + 0.5) * In / Out - 0.5, 0)
//   i0 = floor(src), i1 = i0 + (i0 < In - 1 ? 1 : 0), l1 = src - i0, l0 = 1 - l1
//   out[d] = l0 * x[i0] + l1 * x[i1]                 (In == Out: the identity)
//
// Linear modes clamp a negative src to 0 (cubic does not), and the upper tap
// folds onto the last cell at the right edge. 2-D: rows then columns, i.e.
// out[oh, ow] = sum_{a, b in {0,1}} l_a(oh) l_b(ow) x[i_a(oh), i_b(ow)].
//   x: dinp[i_a(oh), i_b(ow)] += l_a(oh) * l_b(ow) * dout[oh, ow]
// Saves: the two tables only. Shapes: x (N,C,H,W) -> (N,C,OH,OW).
// Kernels and autograd glue: interpolate_separable.cpp.
#include <algorithm>

#include "core/ops/interpolate_separable.h"
#include "core/ops/ops.h"

namespace auxft {
namespace interp {

AxisTable linear_table(int64_t in, int64_t out, bool align_corners, std::optional<double> scale) {
  AxisTable t = AxisTable::zeros(in, out, 2, 2);
  const double step = source_step(in, out, align_corners, scale);
  for (int64_t d = 0; d < out; ++d) {
    int64_t i0 = d, i1 = d;
    double l1 = 0.0;
    if (in != out) {  // torch copies when the sizes agree
      const double src = align_corners ? step * static_cast<double>(d)
                                       : std::max(step * (static_cast<double>(d) + 0.5) - 0.5, 0.0);
      // src >= 0, so truncation is floor. The min never binds for valid
      // sizes; it only keeps a rounding excursion inside the plane.
      i0 = std::min(static_cast<int64_t>(src), in - 1);
      i1 = i0 + (i0 < in - 1 ? 1 : 0);
      l1 = src - static_cast<double>(i0);
    }
    t.index[2 * d] = i0;
    t.index[2 * d + 1] = i1;
    t.weight[2 * d] = 1.0 - l1;
    t.weight[2 * d + 1] = l1;
  }
  return t;
}

}  // namespace interp

Tensor interpolate_bilinear(const Tensor& x, std::array<int64_t, 2> size, bool align_corners) {
  const char* op = op_name(OpId::InterpolateBilinear);
  interp::check_interpolate_args(op, x, size);
  return interp::resample_separable(OpId::InterpolateBilinear, x,
                                    interp::linear_table(x.size(2), size[0], align_corners),
                                    interp::linear_table(x.size(3), size[1], align_corners));
}

}  // namespace auxft
