#include "train/optimizer.h"

#include <cmath>
#include <stdexcept>

#include "core/kernels/parallel.h"
#include "util/parse.h"

namespace auxft::train {

Optimizer::Optimizer(std::vector<ParamGroup> groups) : groups_(std::move(groups)) {
  for (const ParamGroup& g : groups_)
    for (const Tensor& p : g.params)
      if (!p.requires_grad() || !p.is_leaf() || !p.is_contiguous())
        throw std::invalid_argument("optimizer: parameter '" + p.name() + "' of group '" + g.name +
                                    "' must be a contiguous leaf that requires grad");
}

void Optimizer::zero_grad() {
  for (ParamGroup& g : groups_)
    for (Tensor& p : g.params) p.zero_grad();
}

Tensor& Optimizer::slot(size_t group, size_t index, const std::string& name, const Tensor& like) {
  const std::string key = groups_[group].name + "." + std::to_string(index) + "." + name;
  auto it = slots_.find(key);
  if (it == slots_.end()) it = slots_.emplace(key, Tensor::zeros(like.shape(), like.dtype())).first;
  return it->second;
}

std::vector<std::pair<std::string, Tensor>> Optimizer::state() const {
  std::vector<std::pair<std::string, Tensor>> out(slots_.begin(), slots_.end());
  out.emplace_back("steps", Tensor::scalar(static_cast<double>(steps_), DType::f64));
  return out;
}

void Optimizer::load_state(const std::vector<std::pair<std::string, Tensor>>& state) {
  slots_.clear();
  bool have_steps = false;
  for (const auto& [k, t] : state) {
    if (k == "steps") {
      steps_ = static_cast<int64_t>(t.item());
      have_steps = true;
    } else {
      slots_[k] = t.clone();
    }
  }
  if (!have_steps) throw std::invalid_argument("optimizer state: missing 'steps'");
  // Check every slot names an existing parameter of the right shape.
  for (const auto& [k, t] : slots_) {
    const size_t dot1 = k.find('.'), dot2 = k.find('.', dot1 + 1);
    bool ok = false;
    if (dot1 != std::string::npos && dot2 != std::string::npos) {
      const std::string gname = k.substr(0, dot1);
      size_t idx = SIZE_MAX;  // "adam.x.m": not an index, so it matches no parameter (the error below)
      try {
        idx = static_cast<size_t>(util::parse_uint64(k.substr(dot1 + 1, dot2 - dot1 - 1), "optimizer state"));
      } catch (const std::exception&) {
      }
      for (const ParamGroup& g : groups_)
        if (g.name == gname && idx < g.params.size() && g.params[idx].shape() == t.shape()) ok = true;
    }
    if (!ok) throw std::invalid_argument("optimizer state: entry '" + k + "' " + shape_str(t.shape()) +
                                         " matches no parameter");
  }
}

// ---- Adam / AdamW -----------------------------------------------------------

Adam::Adam(std::vector<ParamGroup> groups, AdamOptions opt) : Optimizer(std::move(groups)), opt_(opt) {}

namespace {
template <typename T>
void adam_update(T* p, const T* g, T* m, T* v, int64_t n, double lr, double wd, double b1, double b2, double eps,
                 bool decoupled, int64_t t) {
  const double bc1 = 1.0 - std::pow(b1, static_cast<double>(t));
  const double bc2 = 1.0 - std::pow(b2, static_cast<double>(t));
  const T step_size = static_cast<T>(lr / bc1);
  const T bc2_sqrt = static_cast<T>(std::sqrt(bc2));
  const T tb1 = static_cast<T>(b1), tb2 = static_cast<T>(b2), twd = static_cast<T>(wd), teps = static_cast<T>(eps);
  const T decay = static_cast<T>(1.0 - lr * wd);
  parallel_for(n, 8, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) {
      T grad = g[i];
      if (decoupled) p[i] *= decay;
      else if (wd != 0.0) grad += twd * p[i];
      m[i] = tb1 * m[i] + (T(1) - tb1) * grad;
      v[i] = tb2 * v[i] + (T(1) - tb2) * grad * grad;
      p[i] -= step_size * m[i] / (std::sqrt(v[i]) / bc2_sqrt + teps);
    }
  });
}
}  // namespace

void Adam::step() {
  ++steps_;
  for (size_t gi = 0; gi < groups_.size(); ++gi) {
    ParamGroup& g = groups_[gi];
    for (size_t i = 0; i < g.params.size(); ++i) {
      Tensor& p = g.params[i];
      Tensor grad = p.grad();
      if (!grad.defined()) continue;
      Tensor& m = slot(gi, i, "exp_avg", p);
      Tensor& v = slot(gi, i, "exp_avg_sq", p);
      dispatch_float("adam", p.dtype(), [&](auto tag) {
        using T = decltype(tag);
        adam_update<T>(p.data<T>(), grad.data<T>(), m.data<T>(), v.data<T>(), p.numel(), g.lr, g.weight_decay,
                       opt_.beta1, opt_.beta2, opt_.eps, opt_.decoupled_weight_decay, steps_);
      });
    }
  }
}

// ---- SGD ----------------------------------------------------------------------

Sgd::Sgd(std::vector<ParamGroup> groups, SgdOptions opt) : Optimizer(std::move(groups)), opt_(opt) {}

void Sgd::step() {
  ++steps_;
  for (size_t gi = 0; gi < groups_.size(); ++gi) {
    ParamGroup& g = groups_[gi];
    for (size_t i = 0; i < g.params.size(); ++i) {
      Tensor& p = g.params[i];
      Tensor grad = p.grad();
      if (!grad.defined()) continue;
      Tensor& buf = slot(gi, i, "momentum_buffer", p);
      const bool first = steps_ == 1;
      dispatch_float("sgd", p.dtype(), [&](auto tag) {
        using T = decltype(tag);
        T* pp = p.data<T>();
        const T* gp = grad.data<T>();
        T* bp = buf.data<T>();
        const T mom = static_cast<T>(opt_.momentum), wd = static_cast<T>(g.weight_decay), lr = static_cast<T>(g.lr);
        const int64_t n = p.numel();
        for (int64_t k = 0; k < n; ++k) {
          T d = gp[k] + wd * pp[k];
          if (opt_.momentum != 0.0) {
            bp[k] = first ? d : mom * bp[k] + d;  // torch: the first step copies the gradient
            d = opt_.nesterov ? d + mom * bp[k] : bp[k];
          }
          pp[k] -= lr * d;
        }
      });
    }
  }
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
