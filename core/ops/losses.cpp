// Losses. Pointwise ones, with d = pred - target and g the cotangent of the
// per-element loss (dout itself for Reduction::none, dout/n for mean, dout for sum):
//
//   l1_loss(p, t)          l = |d|                                p: dp += g * sign(d) (0 at d = 0)
//                                                                 t: dt -= g * sign(d)
//   mse_loss(p, t)         l = d^2                                p: dp += g * 2d      t: dt -= g * 2d
//   bce_with_logits(x, t)  l = max(x,0) - x t + log1p(e^-|x|)    x: dx += g * (sigmoid(x) - t)
//                                                                 t: no gradient (must not require one)
// Along a class dim c, with lse = log sum_c e^{x_c} per position:
//   cross_entropy_soft(x, t, dim)  l = sum_c t_c (lse - x_c)       x: dx_c += g * (softmax_c * sum_c t_c - t_c)
//                                                                 t: no gradient (must not require one)
//
// bce's form never exponentiates a positive number, so extreme logits
// (+-700) give finite losses; lse - x_c = (max - x_c) + log sum e^{x - max}
// is a sum of two non-negative terms (no cancellation). Saves: the
// (contiguous) inputs, which are aliases of the caller's tensors unless they
// were non-contiguous, plus, for cross_entropy_soft, the max and
// log sum e^{x - max} per position (kept apart: their sum, rounded to float,
// would lose the softmax's precision when the max is large).
//
// Shapes: pred/logits and target have the same shape and dtype. Reduction
// none keeps it (cross_entropy_soft: without the class dim); mean and sum give
// a 0-d tensor. cross_entropy_soft's mean averages over the positions (all
// dims but the class dim), as torch's F.cross_entropy with probability targets.
// Reductions sum in double over fixed-size chunks, added in chunk order, so the
// result does not depend on the thread count.
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/kernels/dim_tiles.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

// Fixed sizes (not thread-count dependent), so the summation order is fixed.
constexpr int64_t kChunk = 16384;  // elements per partial sum
constexpr int64_t kTile = kDimTile;  // inner positions per cross-entropy task

// sum_{i<n} f(i) in double; deterministic for any thread count.
template <typename F>
double chunked_sum(int64_t n, int64_t cost, F&& f) {
  const int64_t nch = (n + kChunk - 1) / kChunk;
  std::vector<double> part(static_cast<size_t>(nch));
  parallel_for(nch, kChunk * cost, [&](int64_t lo, int64_t hi) {
    for (int64_t c = lo; c < hi; ++c) {
      double a = 0.0;
      for (int64_t i = c * kChunk, e = std::min(n, (c + 1) * kChunk); i < e; ++i) a += f(i);
      part[c] = a;
    }
  });
  double s = 0.0;
  for (double v : part) s += v;
  return s;
}

// pred/logits and target: same shape (no broadcasting, unlike torch's
// warning-only path) and same dtype.
void check_pair(const char* op, const char* a_name, const Tensor& a, const Tensor& b) {
  if (a.shape() != b.shape())
    shape_error(op, std::string(a_name) + " " + shape_str(a.shape()) + " and target " + shape_str(b.shape()) +
                        " must have the same shape");
  if (a.dtype() != b.dtype())
    shape_error(op, std::string(a_name) + " " + dtype_name(a.dtype()) + " " + shape_str(a.shape()) +
                        " and target " + dtype_name(b.dtype()) + " " + shape_str(b.shape()) +
                        " must have the same dtype");
}

// bce/cross-entropy give the target no gradient. A target that requires one
// (grad mode on) would silently get none, unlike torch: refuse it instead.
void refuse_target_grad(const char* op, const Tensor& target) {
  if (needs_grad({&target}))
    shape_error(op, "target " + shape_str(target.shape()) +
                        " requires grad, but this op gives the target no gradient: detach() it");
}

Tensor contiguous_input(const Tensor& x) { return x.is_contiguous() ? x : x.contiguous_copy(); }

// ---- pointwise losses: value l(p, t) and dl/dp --------------------------------

// The three elementwise losses share kernels and node; the kind picks l and dl/dp.
enum class PointKind { l1, mse, bce };

// The per-element loss l(p, t); bce's form never exponentiates a positive number.
template <typename T>
inline T point_value(PointKind k, T p, T t) {
  switch (k) {
    case PointKind::l1: return std::abs(p - t);
    case PointKind::mse: return (p - t) * (p - t);
    case PointKind::bce: return std::max(p, T(0)) - p * t + std::log1p(std::exp(-std::abs(p)));
  }
  return T(0);
}

// dl/dp; the target's derivative is its negative (l1, mse only).
template <typename T>
inline T point_deriv(PointKind k, T p, T t) {
  switch (k) {
    case PointKind::l1: return p > t ? T(1) : (p < t ? T(-1) : T(0));
    case PointKind::mse: return T(2) * (p - t);
    case PointKind::bce: {
      const T e = std::exp(-std::abs(p));  // stable sigmoid
      const T s = p >= T(0) ? T(1) / (T(1) + e) : e / (T(1) + e);
      return s - t;
    }
  }
  return T(0);
}

// p, t (n) -> out (n) for none, or out[0] = sum (/ n for mean). For mean and
// sum no per-element buffer is made: values go straight into the chunk sums.
template <typename T>
void point_loss_forward(PointKind k, T* out, const T* p, const T* t, int64_t n, Reduction r) {
  if (r == Reduction::none) {
    parallel_for(n, 10, [&](int64_t lo, int64_t hi) {
      for (int64_t i = lo; i < hi; ++i) out[i] = point_value(k, p[i], t[i]);
    });
    return;
  }
  const double s = chunked_sum(n, 10, [&](int64_t i) { return static_cast<double>(point_value(k, p[i], t[i])); });
  out[0] = static_cast<T>(r == Reduction::mean ? s / static_cast<double>(n) : s);
}

// dp += gi * dl/dp, dt -= gi * dl/dp (either may be null), gi = g[i] for
// none, g[0] * scale for mean/sum.
template <typename T>
void point_loss_backward(PointKind k, T* dp, T* dt, const T* g, const T* p, const T* t, int64_t n,
                         Reduction r) {
  const bool per_elem = r == Reduction::none;
  const double scale = r == Reduction::mean ? 1.0 / static_cast<double>(n) : 1.0;
  const T g0 = per_elem ? T(0) : static_cast<T>(static_cast<double>(g[0]) * scale);
  parallel_for(n, 10, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) {
      const T v = (per_elem ? g[i] : g0) * point_deriv(k, p[i], t[i]);
      if (dp) dp[i] += v;
      if (dt) dt[i] -= v;
    }
  });
}

// inputs: (pred, target) for l1/mse, (logits) alone for bce.
struct PointLossNode : Node {
  PointKind kind = PointKind::l1;
  Reduction red = Reduction::mean;
  Tensor pred, target;

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    const bool want_t = dinp.size() > 1 && dinp[1].defined();
    if (!dinp[0].defined() && !want_t) return;
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      point_loss_backward<T>(kind, dinp[0].defined() ? dinp[0].data<T>() : nullptr,
                             want_t ? dinp[1].data<T>() : nullptr, dout[0].data<T>(), pred.data<T>(),
                             target.data<T>(), pred.numel(), red);
    });
  }
  void release_saved() override { pred = Tensor(); target = Tensor(); }
};

Tensor point_loss(PointKind kind, OpId id, const char* pred_name, const Tensor& pred_in, const Tensor& target_in,
                  Reduction r) {
  const char* op = op_name(id);
  check_pair(op, pred_name, pred_in, target_in);
  const bool target_has_grad = kind != PointKind::bce;
  if (!target_has_grad) refuse_target_grad(op, target_in);
  const Tensor p = contiguous_input(pred_in), t = contiguous_input(target_in);
  Tensor out = Tensor::empty(r == Reduction::none ? p.shape() : Shape{}, p.dtype());
  dispatch_float(op, p.dtype(), [&](auto tag) {
    using T = decltype(tag);
    point_loss_forward<T>(kind, out.data<T>(), p.data<T>(), t.data<T>(), p.numel(), r);
  });
  const bool record = target_has_grad ? needs_grad({&pred_in, &target_in}) : needs_grad({&pred_in});
  if (record) {
    auto node = target_has_grad ? record_node<PointLossNode>(id, {&pred_in, &target_in}, out)
                                : record_node<PointLossNode>(id, {&pred_in}, out);
    node->kind = kind;
    node->red = r;
    node->pred = p.detach();
    node->target = t.detach();
  }
  return out;
}

// ---- cross entropy with soft targets -------------------------------------------

// x, t viewed as (O, C, I) around the class dim (DimSplit, core/kernels/dim_tiles.h, with D = C);
// a position is an (o, i) pair.

// x, t (O, C, I) -> loss (O, I); stats (2, O, I): the max over C, then log sum exp(x - max).
template <typename T>
void ce_soft_forward(T* loss, T* stats, const T* x, const T* t, const DimSplit& s) {
  const int64_t P = s.outer * s.inner;
  const int64_t C = s.D, I = s.inner;
  for_each_tile(s, C * std::min(kTile, I) * 16, [&](int64_t o, int64_t i0, int64_t w) {
    const T* xb = x + o * C * I + i0;
    const T* tb = t + o * C * I + i0;
    T m[kTile];
    int64_t arg[kTile];
    double lr[kTile], acc[kTile];  // lr: log sum_c exp(x_c - m)
    for (int64_t k = 0; k < w; ++k) {
      m[k] = xb[k];
      arg[k] = 0;
      lr[k] = 0.0;
      acc[k] = 0.0;
    }
    for (int64_t c = 1; c < C; ++c)
      for (int64_t k = 0; k < w; ++k)
        if (xb[c * I + k] > m[k]) {
          m[k] = xb[c * I + k];
          arg[k] = c;
        }
    // sum = 1 + (the terms but the max's): log1p keeps confident rows precise.
    for (int64_t c = 0; c < C; ++c)
      for (int64_t k = 0; k < w; ++k)
        lr[k] += c == arg[k] ? 0.0 : std::exp(static_cast<double>(xb[c * I + k] - m[k]));
    for (int64_t k = 0; k < w; ++k) lr[k] = std::log1p(lr[k]);
    for (int64_t c = 0; c < C; ++c)
      for (int64_t k = 0; k < w; ++k)
        acc[k] += static_cast<double>(tb[c * I + k]) * (static_cast<double>(m[k] - xb[c * I + k]) + lr[k]);
    for (int64_t k = 0; k < w; ++k) {
      loss[o * I + i0 + k] = static_cast<T>(acc[k]);
      stats[o * I + i0 + k] = m[k];
      stats[P + o * I + i0 + k] = static_cast<T>(lr[k]);
    }
  });
}

// dx (O, C, I) += gpos * (softmax * sum_c t - t), softmax = exp((x - max) - logsum),
// gpos = g[o, i] (none)
// or g[0] * scale (mean/sum).
template <typename T>
void ce_soft_backward(T* dx, const T* g, bool per_pos, double scale, const T* x, const T* t, const T* stats,
                      const DimSplit& s) {
  const int64_t P = s.outer * s.inner;
  const int64_t C = s.D, I = s.inner;
  const T g0 = per_pos ? T(0) : static_cast<T>(static_cast<double>(g[0]) * scale);
  for_each_tile(s, C * std::min(kTile, I) * 12, [&](int64_t o, int64_t i0, int64_t w) {
    const int64_t base = o * C * I + i0;
    T ts[kTile], gp[kTile];
    for (int64_t k = 0; k < w; ++k) {
      double a = 0.0;
      for (int64_t c = 0; c < C; ++c) a += static_cast<double>(t[base + c * I + k]);
      ts[k] = static_cast<T>(a);
      gp[k] = per_pos ? g[o * I + i0 + k] : g0;
    }
    for (int64_t c = 0; c < C; ++c)
      for (int64_t k = 0; k < w; ++k) {
        const int64_t j = base + c * I + k;
        const int64_t q = o * I + i0 + k;
        dx[j] += gp[k] * (std::exp((x[j] - stats[q]) - stats[P + q]) * ts[k] - t[j]);
      }
  });
}

// Saves aliases of the logits and target and the 2 values per position that
// rebuild the softmax in backward (no class-sized buffer is kept).
struct CrossEntropySoftNode : Node {
  DimSplit split;
  Reduction red = Reduction::mean;
  Tensor logits, target, stats;  // stats: (2, positions), see ce_soft_forward

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    const double positions = static_cast<double>(split.outer * split.inner);
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      ce_soft_backward<T>(dinp[0].data<T>(), dout[0].data<T>(), red == Reduction::none,
                          red == Reduction::mean ? 1.0 / positions : 1.0, logits.data<T>(), target.data<T>(),
                          stats.data<T>(), split);
    });
  }
  void release_saved() override { logits = Tensor(); target = Tensor(); stats = Tensor(); }
};

}  // namespace

Tensor l1_loss(const Tensor& pred, const Tensor& target, Reduction r) {
  return point_loss(PointKind::l1, OpId::L1Loss, "pred", pred, target, r);
}

Tensor mse_loss(const Tensor& pred, const Tensor& target, Reduction r) {
  return point_loss(PointKind::mse, OpId::MseLoss, "pred", pred, target, r);
}

Tensor bce_with_logits(const Tensor& logits, const Tensor& target, Reduction r) {
  return point_loss(PointKind::bce, OpId::BceWithLogits, "logits", logits, target, r);
}

Tensor cross_entropy_soft(const Tensor& logits_in, const Tensor& target_in, int64_t dim, Reduction r) {
  const char* op = "cross_entropy_soft";
  check_pair(op, "logits", logits_in, target_in);
  refuse_target_grad(op, target_in);
  const Shape& shape = logits_in.shape();
  const int64_t rank = static_cast<int64_t>(shape.size());
  if (dim < -rank || dim >= rank)
    shape_error(op, "class dim " + std::to_string(dim) + " out of range for logits " + shape_str(shape));
  const int64_t d = dim < 0 ? dim + rank : dim;
  if (shape[d] == 0) shape_error(op, "class dim " + std::to_string(dim) + " of logits " + shape_str(shape) + " is empty");
  DimSplit split;
  Shape pos_shape;  // the shape without the class dim
  for (int64_t i = 0; i < rank; ++i) {
    if (i < d) split.outer *= shape[i];
    if (i > d) split.inner *= shape[i];
    if (i != d) pos_shape.push_back(shape[i]);
  }
  split.D = shape[d];
  const Tensor x = contiguous_input(logits_in), t = contiguous_input(target_in);
  Tensor per_pos = Tensor::empty(pos_shape, x.dtype());
  Tensor stats = Tensor::empty({2, numel_of(pos_shape)}, x.dtype());
  Tensor out = r == Reduction::none ? per_pos : Tensor::empty({}, x.dtype());
  dispatch_float(op, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    ce_soft_forward<T>(per_pos.data<T>(), stats.data<T>(), x.data<T>(), t.data<T>(), split);
    if (r != Reduction::none) {
      const T* l = per_pos.data<T>();
      const int64_t n = per_pos.numel();
      const double s = chunked_sum(n, 1, [l](int64_t i) { return static_cast<double>(l[i]); });
      out.data<T>()[0] = static_cast<T>(r == Reduction::mean ? s / static_cast<double>(n) : s);
    }
  });
  if (needs_grad({&logits_in})) {
    auto node = record_node<CrossEntropySoftNode>(OpId::CrossEntropySoft, {&logits_in}, out);
    node->split = split;
    node->red = r;
    node->logits = x.detach();
    node->target = t.detach();
    node->stats = stats;
  }
  return out;
}

}  // namespace auxft
