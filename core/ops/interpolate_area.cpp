// interpolate_area: F.interpolate(x, size, mode="area") = adaptive_avg_pool2d.
//
//   out[oh, ow] = mean of x[h, w] over h in [s(oh), e(oh)), w in [s(ow), e(ow))
//   s(o) = floor(o * In / Out),  e(o) = ceil((o + 1) * In / Out)     (per axis)
//
// Windows of neighbouring outputs may overlap (84 -> 48: widths 2 or 3) or
// repeat a cell (upsampling: width 1), and work for any In, Out >= 1. The
// mean over a rectangle is separable: weight 1 / (e - s) per axis.
//   x: dinp[h, w] += sum over the windows containing (h, w) of dout / area
// Saves: the two tables only. Shapes: x (N,C,H,W) -> (N,C,OH,OW).
// Kernels and autograd glue: interpolate_separable.cpp.
#include <algorithm>

#include "core/ops/interpolate_separable.h"
#include "core/ops/ops.h"

namespace auxft {
namespace interp {

AxisTable area_table(int64_t in, int64_t out) {
  // torch's start_index / end_index (AdaptivePooling.h), in integer
  // arithmetic so that exact multiples land on the right cell.
  auto start = [&](int64_t o) { return (o / out) * in + ((o % out) * in) / out; };
  auto end = [&](int64_t o) { return 1 + ((o + 1) * in - 1) / out; };
  int64_t taps = 0;
  for (int64_t o = 0; o < out; ++o) taps = std::max(taps, end(o) - start(o));
  AxisTable t = AxisTable::zeros(in, out, taps, 0);
  for (int64_t o = 0; o < out; ++o) {
    const int64_t s = start(o), e = end(o);
    t.count[o] = static_cast<int32_t>(e - s);
    for (int64_t k = 0; k < e - s; ++k) {
      t.index[o * t.taps + k] = s + k;
      t.weight[o * t.taps + k] = 1.0 / static_cast<double>(e - s);
    }
  }
  return t;
}

}  // namespace interp

Tensor interpolate_area(const Tensor& x, std::array<int64_t, 2> size) {
  const char* op = op_name(OpId::InterpolateArea);
  interp::check_interpolate_args(op, x, size);
  return interp::resample_separable(OpId::InterpolateArea, x, interp::area_table(x.size(2), size[0]),
                                    interp::area_table(x.size(3), size[1]));
}

}  // namespace auxft
