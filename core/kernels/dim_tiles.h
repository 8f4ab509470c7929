// Ops that work along one dim of a contiguous tensor (softmax, log_softmax,
// cross-entropy over the class dim) view it as (outer, D, inner): element
// (o, d, i) is at (o*D + d)*inner + i. Work is split into tasks of one outer
// index and a tile of up to kDimTile inner positions: wide enough for vector
// loops over i, small enough that per-position scratch stays on the stack.
// Tasks own disjoint output positions, so threads never share an element.
#pragma once

#include <algorithm>
#include <cstdint>
#include <string>

#include "core/kernels/parallel.h"
#include "core/tensor.h"

namespace auxft {

constexpr int64_t kDimTile = 64;

struct DimSplit {
  int64_t outer = 1, D = 1, inner = 1;
};

// The (outer, D, inner) view of shape around dim (a 0-d tensor is one row of
// one element, as torch allows dim 0 / -1 there). Throws naming op on a bad dim.
inline DimSplit split_at(const char* op, const Shape& shape, int64_t dim) {
  const int64_t rank = std::max<int64_t>(static_cast<int64_t>(shape.size()), 1);
  if (dim < -rank || dim >= rank)
    shape_error(op, "dim " + std::to_string(dim) + " out of range for shape " + shape_str(shape));
  DimSplit s;
  if (shape.empty()) return s;
  const int64_t d = dim < 0 ? dim + rank : dim;
  for (int64_t i = 0; i < d; ++i) s.outer *= shape[i];
  s.D = shape[d];
  for (size_t i = d + 1; i < shape.size(); ++i) s.inner *= shape[i];
  return s;
}

// Calls f(o, i0, w) for every task: outer index o, inner positions [i0, i0 + w).
template <typename F>
void for_each_tile(const DimSplit& s, int64_t cost_per_tile, F&& f) {
  const int64_t tiles = (s.inner + kDimTile - 1) / kDimTile;
  parallel_for(s.outer * tiles, cost_per_tile, [&](int64_t lo, int64_t hi) {
    for (int64_t t = lo; t < hi; ++t) {
      const int64_t o = t / tiles, i0 = (t % tiles) * kDimTile;
      f(o, i0, std::min(kDimTile, s.inner - i0));
    }
  });
}

}  // namespace auxft
