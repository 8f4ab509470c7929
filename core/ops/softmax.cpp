// Softmax and log-softmax along one dim (y = op(x), g = dout, sums over the dim):
//
//   softmax(x, d)      y = exp(x - m) / sum exp(x - m),  m = max x     x: dx += y * (g - sum(g * y))
//   log_softmax(x, d)  y = (x - m) - log sum exp(x - m)                x: dx += g - exp(y) * sum(g)
//
// Subtracting the max keeps every exp in (0, 1]: no overflow for any finite
// logits. Saves: the output y (detached). Shapes: x is viewed as
// (outer, D, inner) with D = x.size(dim); out has x's shape (contiguous).
// A row that is all -inf, or holds NaN, gives NaN, as torch. The sum is
// 1 + (the other terms), and log_softmax takes log1p of those: full relative
// precision even for a near one-hot row's max element.
//
// Work is split into (outer, tile of up to kTile inner positions) tasks; the
// loops over a tile run along the contiguous inner axis, so they vectorise
// for dim != last (YOLOv8's DFL takes the softmax over dim 1 of
// (B, 16, 4*A)), and for the last dim a tile is one contiguous row.
// Sums are accumulated in double, in a fixed order (deterministic).
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/kernels/dim_tiles.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

// Tiles of inner positions per task: kDimTile (core/kernels/dim_tiles.h).
constexpr int64_t kTile = kDimTile;

// ---- raw kernels: x, y, dx, dy contiguous (outer, D, inner) ----------------

template <typename T>
void softmax_forward(T* y, const T* x, const DimSplit& s, bool log_out) {
  const int64_t D = s.D, I = s.inner;
  if (D == 0) return;  // nothing to write (and no first element to start the max from)
  for_each_tile(s, D * std::min(kTile, I) * 12, [&](int64_t o, int64_t i0, int64_t w) {
    const T* xb = x + o * D * I + i0;
    T* yb = y + o * D * I + i0;
    T m[kTile];
    int64_t arg[kTile];
    double rest[kTile];
    for (int64_t k = 0; k < w; ++k) {
      m[k] = xb[k];
      arg[k] = 0;
      rest[k] = 0.0;
    }
    for (int64_t d = 1; d < D; ++d)
      for (int64_t k = 0; k < w; ++k)
        if (xb[d * I + k] > m[k]) {
          m[k] = xb[d * I + k];
          arg[k] = d;
        }
    // sum exp(x - m) = 1 + rest, rest over all but the (first) max element:
    // log1p(rest) keeps full relative precision for near one-hot rows, where
    // log(1 + rest) would round (log_softmax of the max ~ -rest).
    for (int64_t d = 0; d < D; ++d)
      for (int64_t k = 0; k < w; ++k) {
        const T e = std::exp(xb[d * I + k] - m[k]);
        if (!log_out) yb[d * I + k] = e;
        rest[k] += d == arg[k] ? 0.0 : static_cast<double>(e);
      }
    if (log_out) {
      T lse[kTile];  // log sum exp(x - m), the same for the whole row
      for (int64_t k = 0; k < w; ++k) lse[k] = static_cast<T>(std::log1p(rest[k]));
      for (int64_t d = 0; d < D; ++d)
        for (int64_t k = 0; k < w; ++k) yb[d * I + k] = (xb[d * I + k] - m[k]) - lse[k];
    } else {
      T inv[kTile];
      for (int64_t k = 0; k < w; ++k) inv[k] = static_cast<T>(1.0 / (1.0 + rest[k]));
      for (int64_t d = 0; d < D; ++d)
        for (int64_t k = 0; k < w; ++k) yb[d * I + k] *= inv[k];
    }
  });
}

// dx, g, y (outer, D, inner):
// softmax:      dx += y * (g - sum_d g*y)
// log_softmax:  dx += g - exp(y) * sum_d g
template <typename T>
void softmax_backward(T* dx, const T* g, const T* y, const DimSplit& s, bool log_out) {
  const int64_t D = s.D, I = s.inner;
  if (D == 0) return;
  for_each_tile(s, D * std::min(kTile, I) * 8, [&](int64_t o, int64_t i0, int64_t w) {
    const int64_t base = o * D * I + i0;
    const T* gb = g + base;
    const T* yb = y + base;
    T* db = dx + base;
    double acc[kTile];
    for (int64_t k = 0; k < w; ++k) acc[k] = 0.0;
    for (int64_t d = 0; d < D; ++d)
      for (int64_t k = 0; k < w; ++k)
        acc[k] += log_out ? static_cast<double>(gb[d * I + k])
                          : static_cast<double>(gb[d * I + k]) * yb[d * I + k];
    T a[kTile];
    for (int64_t k = 0; k < w; ++k) a[k] = static_cast<T>(acc[k]);
    for (int64_t d = 0; d < D; ++d)
      for (int64_t k = 0; k < w; ++k) {
        const int64_t j = d * I + k;
        db[j] += log_out ? gb[j] - std::exp(yb[j]) * a[k] : yb[j] * (gb[j] - a[k]);
      }
  });
}

// ---- autograd glue -----------------------------------------------------------

// Backward needs only y: both VJPs are written in terms of the output.
struct SoftmaxNode : Node {
  DimSplit split;
  bool log_out = false;
  Tensor y;  // detached output

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      softmax_backward<T>(dinp[0].data<T>(), dout[0].data<T>(), y.data<T>(), split, log_out);
    });
  }
  void release_saved() override { y = Tensor(); }
};

Tensor softmax_op(OpId id, const Tensor& x_in, int64_t dim, bool log_out) {
  const char* op = op_name(id);
  const DimSplit split = split_at(op, x_in.shape(), dim);
  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  Tensor out = Tensor::empty(x.shape(), x.dtype());
  dispatch_float(op, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    softmax_forward<T>(out.data<T>(), x.data<T>(), split, log_out);
  });
  if (needs_grad({&x_in})) {
    auto node = record_node<SoftmaxNode>(id, {&x_in}, out);
    node->split = split;
    node->log_out = log_out;
    node->y = out.detach();
  }
  return out;
}

}  // namespace

Tensor softmax(const Tensor& x, int64_t dim) { return softmax_op(OpId::Softmax, x, dim, false); }
Tensor log_softmax(const Tensor& x, int64_t dim) { return softmax_op(OpId::LogSoftmax, x, dim, true); }

}  // namespace auxft
