// Shared machinery of the three resampling ops interpolate_area,
// interpolate_bilinear and interpolate_bicubic (interpolate_*.cpp).
//
// All three are separable linear maps: for a plane x (H,W) -> out (OH,OW),
//   out[oh, ow] = sum_a sum_b  R[oh, a] * K[ow, b] * x[ri(oh, a), ci(ow, b)]
// where (ri, R) is the row table and (ci, K) the column table. Each mode only
// builds its two tables (once per call); resample_separable applies them and
// records the adjoint. Derivations: docs/derivations/interpolate.md.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "core/ops/registry.h"
#include "core/tensor.h"

namespace auxft::interp {

// One axis: output o reads input index[o * taps + k] with weight
// weight[o * taps + k] for k < count[o] (count[o] <= taps; entries past
// count[o] are unused). Indices may repeat within one output (clamped edge
// taps); the adjoint then adds every tap's share into the same element.
struct AxisTable {
  int64_t in = 0, out = 0, taps = 0;
  std::vector<int64_t> index;
  std::vector<double> weight;
  std::vector<int32_t> count;

  // in -> out with `taps` zeroed entries per output, each counting `count`.
  static AxisTable zeros(int64_t in, int64_t out, int64_t taps, int32_t count) {
    AxisTable t;
    t.in = in;
    t.out = out;
    t.taps = taps;
    t.index.assign(static_cast<size_t>(out * taps), 0);
    t.weight.assign(static_cast<size_t>(out * taps), 0.0);
    t.count.assign(static_cast<size_t>(out), count);
    return t;
  }
};

// torch's area_pixel_compute_scale for the linear and cubic modes: the step
// between consecutive source coordinates.
inline double source_step(int64_t in, int64_t out, bool align_corners, std::optional<double> scale) {
  if (align_corners) return out > 1 ? static_cast<double>(in - 1) / static_cast<double>(out - 1) : 0.0;
  return (scale && *scale > 0.0) ? 1.0 / *scale : static_cast<double>(in) / static_cast<double>(out);
}

// Table builders, one per mode (defined in interpolate_<mode>.cpp).
// scale: torch's optional per-axis scale_factor argument. When given (and
// align_corners is false) the source coordinate uses 1/scale instead of
// in/out, as F.interpolate(scale_factor=s) does in torch 1.13.
AxisTable area_table(int64_t in, int64_t out);
AxisTable linear_table(int64_t in, int64_t out, bool align_corners, std::optional<double> scale = {});
AxisTable cubic_table(int64_t in, int64_t out, bool align_corners, std::optional<double> scale = {});

// Throws via shape_error(op, ...) unless x is a floating (N,C,H,W) tensor
// with H, W >= 1 and size = {OH, OW} >= 1.
void check_interpolate_args(const char* op, const Tensor& x, std::array<int64_t, 2> size);

// Applies the tables to every (n, c) plane of x (N,C,H,W) -> (N,C,OH,OW) and,
// when x needs grad, records a node (op id) whose backward is the exact
// adjoint (scatter-add of the same weights).
Tensor resample_separable(OpId id, const Tensor& x, AxisTable rows, AxisTable cols);

// torch's scale_factor form of bicubic: F.interpolate(x, scale_factor=s,
// mode="bicubic", align_corners=ac) with recompute_scale_factor=None. Output
// size floor(in * s); with align_corners=false the sampling step is 1/s, not
// in/out. DINOv2's positional-embedding resize needs this (dinov2.md §4:
// 37 -> 48 with s = 48.1/37). Records the interpolate_bicubic op.
Tensor interpolate_bicubic_scale_factor(const Tensor& x, std::array<double, 2> scale_factor,
                                        bool align_corners);

}  // namespace auxft::interp
