// Reductions (g = dout, broadcast back over the reduced dims):
//
//   sum(x, dims, keepdim)    y = sum over dims of x          x: dx += g
//   mean(x, dims, keepdim)   y = sum over dims of x / count  x: dx += g / count
//   max(x, dim, keepdim)     y = max over dim of x           x: dx[argmax] += g  (first maximal element)
//   argmax(x, dim, keepdim)  index of that element (int64, not differentiable: no node)
//
// dims empty = all dims; negative dims count from the back; a repeated dim
// is an error. Saves: nothing for sum/mean (only the geometry), the argmax
// indices for max. Shapes: out = x.shape with the reduced dims removed (or
// kept as size 1 with keepdim); a full reduction gives a 0-d tensor.
//
// Layout: x (made contiguous) is viewed as (outer O, reduced R, inner I)
// when the reduced dims form one block once size-1 dims are ignored (every
// reduction the models use: all dims, trailing dims, one dim). Otherwise
// (e.g. dims {0, 2} of a 3-d tensor) the forward first copies x permuted to
// (kept..., reduced...), which is (O, R, 1), and the backward walks dx in
// x's own layout with stride-0 reads of g.
//
// Sums accumulate in double, in a fixed order: long rows are cut into
// fixed-size chunks (independent of the thread count), whose partial sums
// are then added in chunk order. Same input -> bitwise same output.
#include <algorithm>
#include <string>
#include <vector>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/kernels/strided.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

// Fixed sizes, never derived from the thread count: that is what makes the
// summation order (and so the rounding) the same on any machine.
constexpr int64_t kChunk = 16384;  // elements per partial sum of a long row
constexpr int64_t kTile = 256;     // inner positions per task when I > 1

std::string dims_str(const std::vector<int64_t>& dims) { return shape_str(Shape(dims.begin(), dims.end())); }

// dim in [-rank, rank) (rank 0 counts as 1: torch lets dim 0 / -1 reduce a 0-d tensor).
int64_t check_dim(const char* op, int64_t dim, const Shape& shape) {
  const int64_t rank = std::max<int64_t>(static_cast<int64_t>(shape.size()), 1);
  if (dim < -rank || dim >= rank)
    shape_error(op, "dim " + std::to_string(dim) + " out of range for shape " + shape_str(shape));
  return dim < 0 ? dim + rank : dim;
}

// How a sum/mean maps x onto its output.
struct ReducePlan {
  Shape out_shape;                 // what the op returns (keepdim applied)
  Shape keep_shape;                // the output with keepdim = true
  std::vector<bool> reduced;       // per dim of x
  int64_t count = 1;               // reduced elements per output element
  bool canonical = true;           // x is (O, R, I) as is
  int64_t outer = 1, R = 1, inner = 1;
};

// Validates dims (range, repeats: errors name the op, the dims and the shape)
// and finds the (O, R, I) view. Example: shape (2, 3, 4, 5), dims {1, 2}:
// O = 2, R = 12, I = 5; dims {0, 2}: not one block -> permuted copy, O = 15, R = 8.
ReducePlan plan_reduce(const char* op, const Shape& shape, const std::vector<int64_t>& dims, bool keepdim) {
  const int64_t rank = static_cast<int64_t>(shape.size());
  ReducePlan p;
  p.reduced.assign(rank, dims.empty());
  for (int64_t d : dims) {
    const int64_t w = check_dim(op, d, shape);
    if (rank == 0) continue;
    if (p.reduced[w])
      shape_error(op, "dim " + std::to_string(d) + " appears more than once in " + dims_str(dims) +
                          " for shape " + shape_str(shape));
    p.reduced[w] = true;
  }
  // The reduced dims of size != 1 must be one contiguous run for the (O, R, I) view.
  int64_t first = -1, last = -1;
  for (int64_t i = 0; i < rank; ++i)
    if (p.reduced[i] && shape[i] != 1) {
      if (first < 0) first = i;
      last = i;
    }
  for (int64_t i = first; i >= 0 && i <= last; ++i)
    if (!p.reduced[i] && shape[i] != 1) p.canonical = false;
  for (int64_t i = 0; i < rank; ++i) {
    p.keep_shape.push_back(p.reduced[i] ? 1 : shape[i]);
    if (!p.reduced[i] || keepdim) p.out_shape.push_back(p.reduced[i] ? 1 : shape[i]);
    if (p.reduced[i]) p.count *= shape[i];
  }
  if (!p.canonical) {  // after the permuted copy: (kept..., reduced...)
    p.outer = numel_of(p.keep_shape);
    p.R = p.count;
  } else if (first >= 0) {
    for (int64_t i = 0; i < first; ++i) p.outer *= shape[i];
    for (int64_t i = first; i <= last; ++i) p.R *= shape[i];
    for (int64_t i = last + 1; i < rank; ++i) p.inner *= shape[i];
  } else {
    p.outer = numel_of(shape);  // nothing of size > 1 is reduced: a copy
  }
  return p;
}

// x's contiguous data with the kept dims first and the reduced dims last
// (one strided copy), which turns any dim set into the (O, R, 1) case.
Tensor kept_then_reduced(const Tensor& x, const std::vector<bool>& reduced) {
  Tensor v = x.detach();
  Shape shape, strides;
  for (int pass = 0; pass < 2; ++pass)
    for (size_t i = 0; i < reduced.size(); ++i)
      if (reduced[i] == (pass == 1)) {
        shape.push_back(x.shape()[i]);
        strides.push_back(x.strides()[i]);
      }
  v.impl().shape = shape;
  v.impl().strides = strides;
  return v.contiguous_copy();
}

// ---- raw kernels ---------------------------------------------------------------

// Sum of p[0..n), in double, with 8 interleaved accumulators (vectorises;
// the order is fixed, so the result is reproducible).
template <typename T>
double sum_run(const T* p, int64_t n) {
  double a[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  int64_t i = 0;
  for (; i + 8 <= n; i += 8)
    for (int k = 0; k < 8; ++k) a[k] += static_cast<double>(p[i + k]);
  double s = ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]));
  for (; i < n; ++i) s += static_cast<double>(p[i]);
  return s;
}

// x (O, R, I) -> out (O, I): out = scale * sum over R.
// I == 1: rows are contiguous; a long row is split into kChunk partial sums
// (parallel), added in chunk order. I > 1: tasks of (o, kTile inner
// positions) sweep R with the tile as the contiguous, vectorised axis.
template <typename T>
void sum_forward(T* out, const T* x, int64_t O, int64_t R, int64_t I, double scale) {
  if (I == 1) {
    const int64_t nch = R > kChunk ? (R + kChunk - 1) / kChunk : 1;
    if (nch == 1) {
      parallel_for(O, R, [&](int64_t lo, int64_t hi) {
        for (int64_t o = lo; o < hi; ++o) out[o] = static_cast<T>(sum_run(x + o * R, R) * scale);
      });
      return;
    }
    std::vector<double> part(static_cast<size_t>(O * nch));
    parallel_for(O * nch, kChunk, [&](int64_t lo, int64_t hi) {
      for (int64_t it = lo; it < hi; ++it) {
        const int64_t o = it / nch, b = (it % nch) * kChunk;
        part[it] = sum_run(x + o * R + b, std::min(kChunk, R - b));
      }
    });
    for (int64_t o = 0; o < O; ++o) {
      double acc = 0.0;
      for (int64_t c = 0; c < nch; ++c) acc += part[o * nch + c];
      out[o] = static_cast<T>(acc * scale);
    }
    return;
  }
  const int64_t tiles = (I + kTile - 1) / kTile;
  parallel_for(O * tiles, R * std::min(I, kTile), [&](int64_t lo, int64_t hi) {
    double acc[kTile];
    for (int64_t t = lo; t < hi; ++t) {
      const int64_t o = t / tiles, i0 = (t % tiles) * kTile, w = std::min(kTile, I - i0);
      for (int64_t k = 0; k < w; ++k) acc[k] = 0.0;
      for (int64_t r = 0; r < R; ++r) {
        const T* row = x + (o * R + r) * I + i0;
        for (int64_t k = 0; k < w; ++k) acc[k] += static_cast<double>(row[k]);
      }
      for (int64_t k = 0; k < w; ++k) out[o * I + i0 + k] = static_cast<T>(acc[k] * scale);
    }
  });
}

// dx (O, R, I) += scale * g (O, I) broadcast over R. Parallel over the O*R
// rows of dx, each written by one thread; (o, r) is stepped, not divided out.
template <typename T>
void sum_backward(T* dx, const T* g, int64_t O, int64_t R, int64_t I, double scale) {
  const T sc = static_cast<T>(scale);
  parallel_for(O * R, I, [&](int64_t lo, int64_t hi) {
    int64_t o = lo / R, r = lo % R;
    for (int64_t row = lo; row < hi; ++row) {
      T* d = dx + row * I;
      const T* gr = g + o * I;
      for (int64_t i = 0; i < I; ++i) d[i] += gr[i] * sc;
      if (++r == R) {
        r = 0;
        ++o;
      }
    }
  });
}

// The non-canonical case: dx (contiguous, x's shape) += scale * g read through
// the keepdim shape's strides with 0 on reduced dims. Sequential (rare path).
template <typename T>
void sum_backward_strided(T* dx, const T* g, const Shape& shape, const ReducePlan& p, double scale) {
  Shape gs = contiguous_strides(p.keep_shape);
  for (size_t i = 0; i < gs.size(); ++i)
    if (p.reduced[i]) gs[i] = 0;
  const T sc = static_cast<T>(scale);
  const int64_t gi = gs.empty() ? 0 : gs.back();
  for_each_row2(shape, contiguous_strides(shape), gs, [&](int64_t od, int64_t og, int64_t n) {
    for (int64_t i = 0; i < n; ++i) dx[od + i] += g[og + i * gi] * sc;
  });
}

// x (O, D, I) -> idx (O, I): first index of the max along D (NaN counts as
// the max, as torch); out (O, I) gets the values when non-null.
template <typename T>
void max_forward(T* out, int64_t* idx, const T* x, int64_t O, int64_t D, int64_t I) {
  const int64_t tiles = (I + kTile - 1) / kTile;
  parallel_for(O * tiles, D * std::min(I, kTile), [&](int64_t lo, int64_t hi) {
    T best[kTile];
    int64_t bi[kTile];
    for (int64_t t = lo; t < hi; ++t) {
      const int64_t o = t / tiles, i0 = (t % tiles) * kTile, w = std::min(kTile, I - i0);
      const T* xb = x + o * D * I + i0;
      for (int64_t k = 0; k < w; ++k) {
        best[k] = xb[k];
        bi[k] = 0;
      }
      for (int64_t d = 1; d < D; ++d)
        for (int64_t k = 0; k < w; ++k) {
          const T v = xb[d * I + k];
          // Strictly greater: ties keep the first index. A NaN wins once.
          if (v > best[k] || (v != v && best[k] == best[k])) {
            best[k] = v;
            bi[k] = d;
          }
        }
      for (int64_t k = 0; k < w; ++k) {
        idx[o * I + i0 + k] = bi[k];
        if (out) out[o * I + i0 + k] = best[k];
      }
    }
  });
}

// dx (O, D, I) at [o, idx[o, i], i] += g (O, I). Each position writes its own element.
template <typename T>
void max_backward(T* dx, const T* g, const int64_t* idx, int64_t O, int64_t D, int64_t I) {
  parallel_for(O * I, 1, [&](int64_t lo, int64_t hi) {
    for (int64_t j = lo; j < hi; ++j) {
      const int64_t o = j / I, i = j % I;
      dx[(o * D + idx[j]) * I + i] += g[j];
    }
  });
}

// ---- autograd glue -------------------------------------------------------------

// sum and mean share the node: mean is sum with scale 1/count. Nothing saved.
struct SumNode : Node {
  ReducePlan plan;
  double scale = 1.0;  // 1 for sum, 1/count for mean

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      T* dx = dinp[0].data<T>();
      const T* g = dout[0].data<T>();
      if (plan.canonical)
        sum_backward<T>(dx, g, plan.outer, plan.R, plan.inner, scale);
      else
        sum_backward_strided<T>(dx, g, inputs[0].shape, plan, scale);
    });
  }
};

// Plans the layout, makes x (O, R, I)-shaped (permuting if needed), sums, records.
Tensor reduce_sum(OpId id, const Tensor& x_in, const std::vector<int64_t>& dims, bool keepdim, bool is_mean) {
  const char* op = op_name(id);
  const ReducePlan plan = plan_reduce(op, x_in.shape(), dims, keepdim);
  const double scale = is_mean ? 1.0 / static_cast<double>(plan.count) : 1.0;  // count 0: mean is NaN
  Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  if (!plan.canonical) x = kept_then_reduced(x, plan.reduced);
  Tensor out = Tensor::empty(plan.out_shape, x.dtype());
  dispatch_float(op, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    sum_forward<T>(out.data<T>(), x.data<T>(), plan.outer, plan.R, plan.inner, scale);
  });
  if (needs_grad({&x_in})) {
    auto node = record_node<SumNode>(id, {&x_in}, out);
    node->plan = plan;
    node->scale = scale;
  }
  return out;
}

// Geometry of a one-dim reduction: x as (O, D, I), and the output shape.
// An empty reduced dim has no max: an error (torch errors too).
struct DimReduce {
  int64_t outer = 1, D = 1, inner = 1;
  Shape out_shape;
};

DimReduce plan_dim(const char* op, const Shape& shape, int64_t dim, bool keepdim) {
  const int64_t d = check_dim(op, dim, shape);
  DimReduce r;
  if (shape.empty()) return r;  // 0-d: the value itself
  for (int64_t i = 0; i < static_cast<int64_t>(shape.size()); ++i) {
    if (i < d) r.outer *= shape[i];
    if (i > d) r.inner *= shape[i];
    if (i != d) r.out_shape.push_back(shape[i]);
    else if (keepdim) r.out_shape.push_back(1);
  }
  r.D = shape[d];
  if (r.D == 0)
    shape_error(op, "cannot reduce over dim " + std::to_string(dim) + " of size 0 in shape " + shape_str(shape));
  return r;
}

// Saves the argmax indices, not x: backward only scatters g to them.
struct MaxNode : Node {
  DimReduce geo;
  Tensor idx;  // int64 (O, I): which element along the dim was the max

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      max_backward<T>(dinp[0].data<T>(), dout[0].data<T>(), idx.data<int64_t>(), geo.outer, geo.D, geo.inner);
    });
  }
  void release_saved() override { idx = Tensor(); }
};

}  // namespace

Tensor sum(const Tensor& x, const std::vector<int64_t>& dims, bool keepdim) {
  return reduce_sum(OpId::Sum, x, dims, keepdim, false);
}

Tensor mean(const Tensor& x, const std::vector<int64_t>& dims, bool keepdim) {
  return reduce_sum(OpId::Mean, x, dims, keepdim, true);
}

// max keeps the argmax (int64, output-shaped) for backward; argmax is the same
// kernel without values or node.
Tensor max(const Tensor& x_in, int64_t dim, bool keepdim) {
  const DimReduce geo = plan_dim("max", x_in.shape(), dim, keepdim);
  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  Tensor out = Tensor::empty(geo.out_shape, x.dtype());
  Tensor idx = Tensor::empty(geo.out_shape, DType::i64);
  dispatch_float("max", x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    max_forward<T>(out.data<T>(), idx.data<int64_t>(), x.data<T>(), geo.outer, geo.D, geo.inner);
  });
  if (needs_grad({&x_in})) {
    auto node = record_node<MaxNode>(OpId::Max, {&x_in}, out);
    node->geo = geo;
    node->idx = idx;
  }
  return out;
}

Tensor argmax(const Tensor& x_in, int64_t dim, bool keepdim) {
  const DimReduce geo = plan_dim("argmax", x_in.shape(), dim, keepdim);
  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  Tensor idx = Tensor::empty(geo.out_shape, DType::i64);
  dispatch_float("argmax", x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    max_forward<T>(static_cast<T*>(nullptr), idx.data<int64_t>(), x.data<T>(), geo.outer, geo.D, geo.inner);
  });
  return idx;
}

}  // namespace auxft
