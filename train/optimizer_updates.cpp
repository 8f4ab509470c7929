// The update rules of train/optimizer.h: Adam / AdamW, SGD, gradient clipping.
//
// Bit-exactness: every element goes through the same operations in the same
// order as the earlier per-parameter scalar loops, so results (and resumed
// runs) are identical; the loops are written so the compiler vectorizes them
// (restrict pointers, the mode as a template argument; this file is built
// with -fno-math-errno so that sqrt vectorizes: IEEE sqrt is exact either way).
#include <algorithm>
#include <cmath>

#include "core/kernels/parallel.h"
#include "train/optimizer.h"

namespace auxft::train {
namespace {

using ParamUpdates = std::vector<ParamUpdate>;

// Calls f(item, lo, hi) over the items' elements laid end to end, that range
// split evenly over the threads in one parallel region (lo, hi index into the item).
template <typename F>
void for_each_item_range(const ParamUpdates& items, int64_t cost_per_element, F&& f) {
  std::vector<int64_t> start(items.size() + 1, 0);
  for (size_t k = 0; k < items.size(); ++k) start[k + 1] = start[k] + items[k].numel;
  parallel_for(start.back(), cost_per_element, [&](int64_t lo, int64_t hi) {
    size_t k = static_cast<size_t>(std::upper_bound(start.begin(), start.end(), lo) - start.begin()) - 1;
    for (; k < items.size() && start[k] < hi; ++k) {
      const int64_t a = std::max(lo, start[k]) - start[k], b = std::min(hi, start[k + 1]) - start[k];
      if (a < b) f(items[k], a, b);
    }
  });
}

// ---- Adam / AdamW -----------------------------------------------------------

template <typename T>
struct AdamScalars {
  T step_size, bc2_sqrt, b1, b2, wd, eps, decay;
};

// AdamW's decay is its own pass so that p * decay is rounded before the
// update, as it was when the loop stored it (contracted into one fma with
// the update below, it would round differently).
template <typename T, bool kDecoupled>
void adam_range(T* __restrict p, const T* __restrict g, T* __restrict m, T* __restrict v, int64_t lo, int64_t hi,
                const AdamScalars<T> s, bool l2) {
  if (kDecoupled)
    for (int64_t i = lo; i < hi; ++i) p[i] *= s.decay;
  for (int64_t i = lo; i < hi; ++i) {
    T grad = g[i];
    if (!kDecoupled && l2) grad += s.wd * p[i];
    m[i] = s.b1 * m[i] + (T(1) - s.b1) * grad;
    v[i] = s.b2 * v[i] + (T(1) - s.b2) * grad * grad;
    p[i] -= s.step_size * m[i] / (std::sqrt(v[i]) / s.bc2_sqrt + s.eps);
  }
}

template <typename T>
void adam_item(const ParamUpdate& it, int64_t lo, int64_t hi, const AdamOptions& o, double bc1, double bc2) {
  const AdamScalars<T> s{static_cast<T>(it.lr / bc1), static_cast<T>(std::sqrt(bc2)),
                         static_cast<T>(o.beta1),     static_cast<T>(o.beta2),
                         static_cast<T>(it.weight_decay), static_cast<T>(o.eps),
                         static_cast<T>(1.0 - it.lr * it.weight_decay)};
  T* p = static_cast<T*>(it.param);
  const T* g = static_cast<const T*>(it.grad);
  T* m = static_cast<T*>(it.slot0);
  T* v = static_cast<T*>(it.slot1);
  if (o.decoupled_weight_decay) adam_range<T, true>(p, g, m, v, lo, hi, s, false);
  else adam_range<T, false>(p, g, m, v, lo, hi, s, it.weight_decay != 0.0);
}

// ---- SGD ----------------------------------------------------------------------

// d = g + wd p; with momentum b = first ? d : mom b + d and
// d = nesterov ? d + mom b : b; then p -= lr d.
template <typename T, bool kMomentum, bool kNesterov>
void sgd_range(T* __restrict p, const T* __restrict g, T* __restrict b, int64_t lo, int64_t hi, T mom, T wd, T lr,
               bool first) {
  for (int64_t k = lo; k < hi; ++k) {
    T d = g[k] + wd * p[k];
    if (kMomentum) {
      b[k] = first ? d : mom * b[k] + d;  // torch: the first step copies the gradient
      d = kNesterov ? d + mom * b[k] : b[k];
    }
    p[k] -= lr * d;
  }
}

template <typename T>
void sgd_item(const ParamUpdate& it, int64_t lo, int64_t hi, const SgdOptions& o, bool first) {
  const T mom = static_cast<T>(o.momentum), wd = static_cast<T>(it.weight_decay), lr = static_cast<T>(it.lr);
  T* p = static_cast<T*>(it.param);
  const T* g = static_cast<const T*>(it.grad);
  T* b = static_cast<T*>(it.slot0);
  if (o.momentum == 0.0) sgd_range<T, false, false>(p, g, b, lo, hi, mom, wd, lr, first);
  else if (o.nesterov) sgd_range<T, true, true>(p, g, b, lo, hi, mom, wd, lr, first);
  else sgd_range<T, true, false>(p, g, b, lo, hi, mom, wd, lr, first);
}

}  // namespace

Adam::Adam(std::vector<ParamGroup> groups, AdamOptions opt)
    : Optimizer(std::move(groups), {"exp_avg", "exp_avg_sq"}), opt_(opt) {}

void Adam::step() {
  const ParamUpdates items = step_items();
  ++steps_;
  const double bc1 = 1.0 - std::pow(opt_.beta1, static_cast<double>(steps_));
  const double bc2 = 1.0 - std::pow(opt_.beta2, static_cast<double>(steps_));
  for_each_item_range(items, 8, [&](const ParamUpdate& it, int64_t lo, int64_t hi) {
    if (it.dtype == DType::f32) adam_item<float>(it, lo, hi, opt_, bc1, bc2);
    else adam_item<double>(it, lo, hi, opt_, bc1, bc2);  // step_items admits floating dtypes only
  });
}

Sgd::Sgd(std::vector<ParamGroup> groups, SgdOptions opt)
    : Optimizer(std::move(groups), {"momentum_buffer"}), opt_(opt) {}

void Sgd::step() {
  const ParamUpdates items = step_items();
  ++steps_;
  const bool first = steps_ == 1;
  for_each_item_range(items, 4, [&](const ParamUpdate& it, int64_t lo, int64_t hi) {
    if (it.dtype == DType::f32) sgd_item<float>(it, lo, hi, opt_, first);
    else sgd_item<double>(it, lo, hi, opt_, first);
  });
}

double clip_grad_norm(const std::vector<Tensor>& params, double max_norm) {
  double sq = 0.0;
  for (const Tensor& p : params) {
    Tensor g = p.grad();
    if (!g.defined()) continue;
    dispatch_float("clip_grad_norm", g.dtype(), [&](auto tag) {
      using T = decltype(tag);
      const T* d = g.data<T>();
      const int64_t n = g.numel();
      for (int64_t i = 0; i < n; ++i) sq += static_cast<double>(d[i]) * static_cast<double>(d[i]);
    });
  }
  const double norm = std::sqrt(sq);
  const double coef = max_norm / (norm + 1e-6);
  if (coef < 1.0)
    for (const Tensor& p : params) {
      Tensor g = p.grad();
      if (!g.defined()) continue;
      dispatch_float("clip_grad_norm", g.dtype(), [&](auto tag) {
        using T = decltype(tag);
        T* d = g.data<T>();
        const int64_t n = g.numel();
        for (int64_t i = 0; i < n; ++i) d[i] *= static_cast<T>(coef);
      });
    }
  return norm;
}

}  // namespace auxft::train
