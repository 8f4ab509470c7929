// Indexing by an int64 index tensor: torch.index_select and torch.gather.
//
//   index_select(x, dim, idx)   idx 1-D (length L):  out[..., j, ...] = x[..., idx[j], ...]
//     x: dx[..., idx[j], ...] += dout[..., j, ...]
//   gather(x, dim, idx)         idx of x's rank, idx.size(k) <= x.size(k) for k != dim:
//                               out[i_0, .., i_dim, .., i_r] = x[i_0, .., idx[i], .., i_r]; out has idx's shape
//     x: dx[i_0, .., idx[i], .., i_r] += dout[i]
//   idx: no gradient (integer).
//
// Saves: the (contiguous) index and the geometry. Shapes: see above; values
// must lie in [0, x.size(dim)), else the op throws naming itself, the bad
// value, the dim and the shapes (checked before any work is done).
//
// Both backward passes are scatter-adds where an index may repeat, so several
// dout entries land in one dx entry. For determinism the work is split only
// over (outer, inner-block) pairs, which write disjoint parts of dx; each pair
// walks the indexed dim j = 0, 1, ... in order, so every dx entry receives its
// contributions in the same order whatever the thread count. No atomics.
// Forward passes accept f32, f64 and i64 x (gathering labels is common).
#include <algorithm>
#include <cstring>
#include <vector>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

// Inner dims are cut into blocks of this many elements for the backward split.
constexpr int64_t kInnerBlock = 256;

// dispatch_float plus int64 (forward only: integer tensors carry no gradient).
template <typename F>
decltype(auto) dispatch_any(const char* op, DType dt, F&& f) {
  if (dt == DType::i64) return f(int64_t{});
  return dispatch_float(op, dt, std::forward<F>(f));
}

// The index as a contiguous int64 tensor, or a named error.
Tensor contiguous_index(const char* op, const Tensor& index, const Tensor& x) {
  if (!index.defined()) shape_error(op, "index is undefined (x " + shape_str(x.shape()) + ")");
  if (index.dtype() != DType::i64)
    shape_error(op, std::string("index must be int64, got ") + dtype_name(index.dtype()) + " " +
                        shape_str(index.shape()));
  return index.is_contiguous() ? index : index.contiguous_copy();
}

// Throws naming op, the first out-of-range value, the dim and the shapes.
void check_range(const char* op, const int64_t* idx, int64_t n, int64_t size, int64_t d, const Tensor& x,
                 const Tensor& index) {
  for (int64_t i = 0; i < n; ++i)
    if (idx[i] < 0 || idx[i] >= size)
      shape_error(op, "index " + std::to_string(idx[i]) + " is out of range for dim " + std::to_string(d) +
                          " of size " + std::to_string(size) + " (x " + shape_str(x.shape()) + ", index " +
                          shape_str(index.shape()) + ")");
}

// ---- index_select ------------------------------------------------------------
// x (outer, S, inner), out (outer, L, inner), idx (L).

// Whole rows of `inner` elements are copied, so any dtype works (esz bytes each).
void index_select_forward(char* out, const char* x, const int64_t* idx, int64_t outer, int64_t S,
                          int64_t L, int64_t inner, size_t esz) {
  parallel_for(outer * L, inner, [&](int64_t lo, int64_t hi) {
    for (int64_t r = lo; r < hi; ++r) {
      const int64_t o = r / L, j = r % L;
      std::memcpy(out + r * inner * esz, x + (o * S + idx[j]) * inner * esz, static_cast<size_t>(inner) * esz);
    }
  });
}

template <typename T>
void index_select_backward(T* dx, const T* dout, const int64_t* idx, int64_t outer, int64_t S, int64_t L,
                           int64_t inner) {
  const int64_t nblk = (inner + kInnerBlock - 1) / kInnerBlock;
  parallel_for(outer * nblk, L * std::min(inner, kInnerBlock), [&](int64_t lo, int64_t hi) {
    for (int64_t item = lo; item < hi; ++item) {
      const int64_t o = item / nblk, b0 = (item % nblk) * kInnerBlock, b1 = std::min(inner, b0 + kInnerBlock);
      // j ascending: repeated indices add up in a fixed order.
      for (int64_t j = 0; j < L; ++j) {
        T* d = dx + (o * S + idx[j]) * inner;
        const T* g = dout + (o * L + j) * inner;
        for (int64_t i = b0; i < b1; ++i) d[i] += g[i];
      }
    }
  });
}

// Saves the index and the (outer, S, L, inner) geometry.
struct IndexSelectNode : Node {
  Tensor index;
  int64_t outer = 1, S = 0, L = 0, inner = 1;
  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    const Tensor g = dout[0].is_contiguous() ? dout[0] : dout[0].contiguous_copy();
    dispatch_float(name(), g.dtype(), [&](auto tag) {
      using T = decltype(tag);
      index_select_backward<T>(dinp[0].data<T>(), g.data<T>(), index.data<int64_t>(), outer, S, L, inner);
    });
  }
  void release_saved() override { index = Tensor(); }
};

// ---- gather --------------------------------------------------------------------
// idx/out viewed as (outer, J, inner) around dim; x reached through its own
// strides: x offset = xo[o] + idx * x_stride_dim + xi[i], where xo / xi map the
// flat outer / inner positions of idx to offsets in x (idx may be smaller than
// x in the dims other than dim, so idx's flat layout differs from x's).
struct GatherGeometry {
  int64_t outer = 1, J = 0, inner = 1, x_stride = 1;
  std::vector<int64_t> xo, xi;
};

GatherGeometry gather_geometry(const Shape& xs, const Shape& is, int64_t d) {
  GatherGeometry g;
  const Shape st = contiguous_strides(xs);
  const int64_t r = static_cast<int64_t>(is.size());
  for (int64_t k = 0; k < d; ++k) g.outer *= is[k];
  for (int64_t k = d + 1; k < r; ++k) g.inner *= is[k];
  g.J = is[d];
  g.x_stride = st[d];
  // Flat position -> offset, odometer over dims [from, to) of idx's shape,
  // stepping with x's strides.
  auto offsets = [&](int64_t from, int64_t to, int64_t count) {
    std::vector<int64_t> off(static_cast<size_t>(count), 0);
    std::vector<int64_t> c(static_cast<size_t>(r), 0);
    int64_t cur = 0;
    for (int64_t p = 0; p < count; ++p) {
      off[p] = cur;
      for (int64_t k = to - 1; k >= from; --k) {
        cur += st[k];
        if (++c[k] < is[k]) break;
        cur -= st[k] * is[k];
        c[k] = 0;
      }
    }
    return off;
  };
  g.xo = offsets(0, d, g.outer);
  g.xi = offsets(d + 1, r, g.inner);
  return g;
}

template <typename T>
void gather_forward(T* out, const T* x, const int64_t* idx, const GatherGeometry& g) {
  parallel_for(g.outer * g.J, g.inner, [&](int64_t lo, int64_t hi) {
    for (int64_t row = lo; row < hi; ++row) {
      const int64_t o = row / g.J;
      const int64_t* ir = idx + row * g.inner;
      T* orow = out + row * g.inner;
      for (int64_t i = 0; i < g.inner; ++i) orow[i] = x[g.xo[o] + ir[i] * g.x_stride + g.xi[i]];
    }
  });
}

template <typename T>
void gather_backward(T* dx, const T* dout, const int64_t* idx, const GatherGeometry& g) {
  const int64_t nblk = (g.inner + kInnerBlock - 1) / kInnerBlock;
  parallel_for(g.outer * nblk, g.J * std::min(g.inner, kInnerBlock), [&](int64_t lo, int64_t hi) {
    for (int64_t item = lo; item < hi; ++item) {
      const int64_t o = item / nblk, b0 = (item % nblk) * kInnerBlock, b1 = std::min(g.inner, b0 + kInnerBlock);
      // j ascending, as in index_select_backward.
      for (int64_t j = 0; j < g.J; ++j) {
        const int64_t row = (o * g.J + j) * g.inner;
        for (int64_t i = b0; i < b1; ++i) dx[g.xo[o] + idx[row + i] * g.x_stride + g.xi[i]] += dout[row + i];
      }
    }
  });
}

// Saves the index and its precomputed offset tables.
struct GatherNode : Node {
  Tensor index;
  GatherGeometry geo;
  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    const Tensor g = dout[0].is_contiguous() ? dout[0] : dout[0].contiguous_copy();
    dispatch_float(name(), g.dtype(), [&](auto tag) {
      using T = decltype(tag);
      gather_backward<T>(dinp[0].data<T>(), g.data<T>(), index.data<int64_t>(), geo);
    });
  }
  void release_saved() override {
    index = Tensor();
    geo = {};
  }
};

}  // namespace

// Requires: x of rank >= 1; index int64, 0-D or 1-D, values in [0, x.size(dim)).
// Ensures: a fresh contiguous tensor, x's shape with size(dim) = index.numel().
Tensor index_select(const Tensor& x_in, int64_t dim, const Tensor& index_in) {
  constexpr const char* op = "index_select";
  if (x_in.dim() == 0) shape_error(op, "x must have at least one dim, got shape []");
  const int64_t d = wrap_dim(op, dim, x_in.dim());
  const Tensor index = contiguous_index(op, index_in, x_in);
  // A 0-D index selects one slice and keeps the dim (size 1), as torch.
  if (index.dim() > 1)
    shape_error(op, "index must be 1-D, got " + shape_str(index.shape()) + " for x " + shape_str(x_in.shape()));
  const Shape& s = x_in.shape();
  const int64_t L = index.numel(), S = s[d];
  // Validate every value before reading x, so a bad index never reads out of bounds.
  check_range(op, index.data<int64_t>(), L, S, d, x_in, index);
  int64_t outer = 1, inner = 1;
  for (int64_t k = 0; k < d; ++k) outer *= s[k];
  for (int64_t k = d + 1; k < x_in.dim(); ++k) inner *= s[k];

  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  Shape out_shape = s;
  out_shape[d] = L;
  Tensor out = Tensor::empty(out_shape, x.dtype());
  index_select_forward(static_cast<char*>(out.raw_data()), static_cast<const char*>(x.raw_data()),
                       index.data<int64_t>(), outer, S, L, inner, dtype_size(x.dtype()));
  if (needs_grad({&x_in})) {
    auto node = record_node<IndexSelectNode>(OpId::IndexSelect, {&x_in}, out);
    // The index is saved as is: it has no gradient and is never modified here.
    node->index = index.detach();
    node->outer = outer;
    node->S = S;
    node->L = L;
    node->inner = inner;
  }
  return out;
}

// Requires: index int64 of x's rank, index.size(k) <= x.size(k) for k != dim,
// values in [0, x.size(dim)). Ensures: a fresh contiguous tensor of index's shape.
Tensor gather(const Tensor& x_in, int64_t dim, const Tensor& index_in) {
  constexpr const char* op = "gather";
  if (x_in.dim() == 0) shape_error(op, "x must have at least one dim, got shape []");
  const int64_t d = wrap_dim(op, dim, x_in.dim());
  const Tensor index = contiguous_index(op, index_in, x_in);
  const Shape& xs = x_in.shape();
  const Shape& is = index.shape();
  // torch.gather's shape rule: same rank, no larger outside dim.
  bool ok = index.dim() == x_in.dim();
  for (int64_t k = 0; ok && k < x_in.dim(); ++k) ok = k == d || is[k] <= xs[k];
  if (!ok)
    shape_error(op, "index " + shape_str(is) + " must have the rank of x " + shape_str(xs) +
                        " and no larger sizes outside dim " + std::to_string(d));
  // Validate every value before reading x, so a bad index never reads out of bounds.
  check_range(op, index.data<int64_t>(), index.numel(), xs[d], d, x_in, index);

  // The offset tables assume x contiguous (dx, the gradient buffer, is too).
  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  GatherGeometry geo = gather_geometry(xs, is, d);
  Tensor out = Tensor::empty(is, x.dtype());
  dispatch_any(op, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    gather_forward<T>(out.data<T>(), x.data<T>(), index.data<int64_t>(), geo);
  });
  if (needs_grad({&x_in})) {
    auto node = record_node<GatherNode>(OpId::Gather, {&x_in}, out);
    node->index = index.detach();
    node->geo = std::move(geo);
  }
  return out;
}

}  // namespace auxft
