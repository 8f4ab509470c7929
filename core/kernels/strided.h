// Walking a strided N-d view in logical (row-major) order.
#pragma once

#include <cstdint>
#include <vector>

#include "core/tensor.h"

namespace auxft {

// Calls f(offset_a, offset_b, n_inner) for every run of the innermost dim,
// where offset_x is the element offset (relative to each view's base) of the
// run's first element in view x, and the run has stride inner_a / inner_b.
// Both views have the same logical shape. Sequential.
template <typename F>
void for_each_row2(const Shape& shape, const Shape& strides_a, const Shape& strides_b, F&& f) {
  const int64_t rank = static_cast<int64_t>(shape.size());
  if (rank == 0) {
    f(int64_t{0}, int64_t{0}, int64_t{1});
    return;
  }
  for (int64_t s : shape)
    if (s == 0) return;
  const int64_t inner = shape[rank - 1];
  std::vector<int64_t> idx(rank, 0);
  int64_t off_a = 0, off_b = 0;
  while (true) {
    f(off_a, off_b, inner);
    // Advance the outer counters (dims 0..rank-2), odometer style.
    int64_t d = rank - 2;
    while (d >= 0) {
      idx[d]++;
      off_a += strides_a[d];
      off_b += strides_b[d];
      if (idx[d] < shape[d]) break;
      off_a -= strides_a[d] * shape[d];
      off_b -= strides_b[d] * shape[d];
      idx[d] = 0;
      d--;
    }
    if (d < 0) return;
  }
}

// Copies a strided view src (logical shape `shape`) into contiguous dst.
template <typename TD, typename TS>
void strided_to_contiguous(TD* dst, const TS* src, const Shape& shape, const Shape& src_strides) {
  const Shape dst_strides = contiguous_strides(shape);
  const int64_t rank = static_cast<int64_t>(shape.size());
  const int64_t inner_s = rank ? src_strides[rank - 1] : 1;
  for_each_row2(shape, dst_strides, src_strides, [&](int64_t od, int64_t os, int64_t n) {
    TD* d = dst + od;
    const TS* s = src + os;
    if (inner_s == 1)
      for (int64_t i = 0; i < n; ++i) d[i] = static_cast<TD>(s[i]);
    else
      for (int64_t i = 0; i < n; ++i) d[i] = static_cast<TD>(s[i * inner_s]);
  });
}

}  // namespace auxft

namespace auxft {

// Strides of x viewed at a broadcast shape `out` (x's dims right-aligned;
// broadcast dims get stride 0). x must be contiguous.
inline Shape broadcast_strides(const Shape& x_shape, const Shape& out) {
  Shape st(out.size(), 0);
  const Shape xs = contiguous_strides(x_shape);
  const int64_t lead = static_cast<int64_t>(out.size() - x_shape.size());
  for (size_t i = 0; i < x_shape.size(); ++i)
    st[lead + i] = x_shape[i] == 1 ? 0 : xs[i];
  return st;
}

// Like for_each_row2 with three views: f(off_out, off_a, off_b, n).
template <typename F>
void for_each_row3(const Shape& shape, const Shape& so, const Shape& sa, const Shape& sb, F&& f) {
  const int64_t rank = static_cast<int64_t>(shape.size());
  if (rank == 0) {
    f(int64_t{0}, int64_t{0}, int64_t{0}, int64_t{1});
    return;
  }
  for (int64_t s : shape)
    if (s == 0) return;
  const int64_t inner = shape[rank - 1];
  std::vector<int64_t> idx(rank, 0);
  int64_t o = 0, a = 0, b = 0;
  while (true) {
    f(o, a, b, inner);
    int64_t d = rank - 2;
    while (d >= 0) {
      idx[d]++;
      o += so[d]; a += sa[d]; b += sb[d];
      if (idx[d] < shape[d]) break;
      o -= so[d] * shape[d]; a -= sa[d] * shape[d]; b -= sb[d] * shape[d];
      idx[d] = 0;
      d--;
    }
    if (d < 0) return;
  }
}

}  // namespace auxft
