#include "train/ema.h"

#include <cmath>
#include <stdexcept>

#include "core/autograd/grad_mode.h"

namespace auxft::train {
namespace {

NamedTensors deep_copy(const NamedTensors& live) {
  NamedTensors out;
  for (const auto& [k, t] : live) out.emplace_back(k, t.detach().clone());
  return out;
}

void check_same(const NamedTensors& shadow, const NamedTensors& live) {
  if (shadow.size() != live.size()) throw std::invalid_argument("ema: the model's tensor list changed");
  for (size_t i = 0; i < live.size(); ++i)
    if (shadow[i].first != live[i].first || shadow[i].second.shape() != live[i].second.shape())
      throw std::invalid_argument("ema: tensor '" + live[i].first + "' does not match the shadow's '" +
                                  shadow[i].first + "'");
}

// s <- a * s + (1 - a) * x, elementwise, in place.
void blend(Tensor& s, const Tensor& x, double a) {
  dispatch_float("ema", s.dtype(), [&](auto tag) {
    using T = decltype(tag);
    if (x.dtype() != s.dtype()) throw std::invalid_argument("ema: dtype changed for a tensor");
    T* sp = s.data<T>();
    const Tensor xc = x.is_contiguous() ? x : x.contiguous_copy();
    const T* xp = xc.data<T>();
    const T ta = static_cast<T>(a), tb = static_cast<T>(1.0 - a);
    const int64_t n = s.numel();
    for (int64_t i = 0; i < n; ++i) sp[i] = ta * sp[i] + tb * xp[i];
  });
}

}  // namespace

BlendEma::BlendEma(const NamedTensors& live, double keep, int every, std::vector<std::string> free)
    : shadow_(deep_copy(live)), keep_(keep), every_(every), free_(std::move(free)) {}

void BlendEma::update(const NamedTensors& live, int64_t step) {
  if (every_ <= 0 || step % every_ != 0) return;
  check_same(shadow_, live);
  for (size_t i = 0; i < live.size(); ++i) {
    Tensor& s = shadow_[i].second;
    const Tensor& x = live[i].second;
    bool is_free = false;
    for (const std::string& f : free_) is_free = is_free || live[i].first.find(f) != std::string::npos;
    if (is_free || x.dtype() == DType::i64) s.copy_(x);
    else blend(s, x, keep_);
    // Load the blend back into the live model (the reference's load_state_dict).
    Tensor live_t = x;
    live_t.copy_(s);
  }
}

ModelEma::ModelEma(const NamedTensors& live, double decay, double tau)
    : shadow_(deep_copy(live)), decay_(decay), tau_(tau) {}

double ModelEma::current_decay() const { return decay_ * (1.0 - std::exp(-static_cast<double>(updates_) / tau_)); }

void ModelEma::update(const NamedTensors& live) {
  check_same(shadow_, live);
  ++updates_;
  const double d = current_decay();
  for (size_t i = 0; i < live.size(); ++i) {
    if (live[i].second.dtype() == DType::i64) shadow_[i].second.copy_(live[i].second);
    else blend(shadow_[i].second, live[i].second, d);
  }
}

}  // namespace auxft::train
