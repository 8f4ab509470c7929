#include "train/ema.h"

#include <cmath>
#include <stdexcept>

#include "train/flat_buffer.h"

namespace auxft::train {
namespace {

// A detached copy of `live` whose tensors are views into one allocation.
NamedTensors flat_copy(const NamedTensors& live) {
  std::vector<FlatSpec> specs;
  for (const auto& [k, t] : live) specs.push_back({t.shape(), t.dtype()});
  std::vector<Tensor> views = make_flat_views(specs);
  NamedTensors out;
  out.reserve(live.size());
  for (size_t i = 0; i < live.size(); ++i) {
    views[i].copy_(live[i].second);
    out.emplace_back(live[i].first, views[i]);
  }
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

bool contains_any(const std::string& name, const std::vector<std::string>& parts) {
  for (const std::string& p : parts)
    if (name.find(p) != std::string::npos) return true;
  return false;
}

std::vector<bool> fixed_flags(const NamedTensors& live, const std::set<std::string>& fixed) {
  std::vector<bool> flags;
  for (const auto& [k, t] : live) flags.push_back(fixed.count(k) > 0);
  return flags;
}

}  // namespace

Ema::~Ema() = default;

void Ema::restore_shadow(const NamedTensors& saved, const std::string& file) {
  NamedTensors& mine = shadow();
  if (mine.size() != saved.size()) throw std::runtime_error(file + ": EMA entries do not match the model");
  for (size_t i = 0; i < mine.size(); ++i)
    if (mine[i].first != saved[i].first)
      throw std::runtime_error(file + ": EMA entry '" + saved[i].first + "' where '" + mine[i].first +
                               "' was expected");
  for (size_t i = 0; i < mine.size(); ++i) mine[i].second.copy_(saved[i].second);
}

BlendEma::BlendEma(const NamedTensors& live, double keep, int every, std::vector<std::string> free,
                   const std::set<std::string>& fixed)
    : shadow_(flat_copy(live)), is_fixed_(fixed_flags(live, fixed)), keep_(keep), every_(every) {
  for (const auto& [k, t] : live) is_free_.push_back(contains_any(k, free));
}

void BlendEma::update(const NamedTensors& live, int64_t step) {
  if (every_ <= 0 || step % every_ != 0) return;
  check_same(shadow_, live);
  for (size_t i = 0; i < live.size(); ++i) {
    if (is_fixed_[i]) continue;
    Tensor& s = shadow_[i].second;
    const Tensor& x = live[i].second;
    if (is_free_[i] || x.dtype() == DType::i64) s.copy_(x);
    else blend(s, x, keep_);
    // Load the blend back into the live model (the reference's load_state_dict).
    Tensor live_t = x;
    live_t.copy_(s);
  }
}

ModelEma::ModelEma(const NamedTensors& live, double decay, double tau, const std::set<std::string>& fixed)
    : shadow_(flat_copy(live)), is_fixed_(fixed_flags(live, fixed)), decay_(decay), tau_(tau) {}

double ModelEma::current_decay() const { return decay_ * (1.0 - std::exp(-static_cast<double>(updates_) / tau_)); }

void ModelEma::update(const NamedTensors& live, int64_t) { update(live); }

void ModelEma::update(const NamedTensors& live) {
  check_same(shadow_, live);
  ++updates_;
  const double d = current_decay();
  for (size_t i = 0; i < live.size(); ++i) {
    if (is_fixed_[i]) continue;
    if (live[i].second.dtype() == DType::i64) shadow_[i].second.copy_(live[i].second);
    else blend(shadow_[i].second, live[i].second, d);
  }
}

std::unique_ptr<Ema> make_ema(const std::string& kind, const NamedTensors& live, const EmaScope& scope) {
  if (kind == "blend") {
    std::vector<std::string> free = scope.blend_all ? std::vector<std::string>{} : BlendEma::pretraining_free();
    if (!scope.blend_bn_statistics) free.insert(free.end(), {".running_mean", ".running_var"});
    return std::make_unique<BlendEma>(live, 0.6, 10, free, scope.fixed);
  }
  if (kind == "model") return std::make_unique<ModelEma>(live, 0.9999, 2000.0, scope.fixed);
  if (kind == "none") return std::make_unique<NoEma>();
  throw std::invalid_argument("ema: unknown kind '" + kind + "' (expected blend, model or none)");
}

EmaSwapGuard::EmaSwapGuard(const Ema& ema, NamedTensors live) : live_(std::move(live)) {
  if (!ema.evaluates_shadow()) return;
  const NamedTensors& shadow = ema.shadow();
  check_same(shadow, live_);
  saved_.reserve(live_.size());
  for (const auto& [k, t] : live_) saved_.push_back(t.clone());
  for (size_t i = 0; i < live_.size(); ++i) live_[i].second.copy_(shadow[i].second);
}

EmaSwapGuard::~EmaSwapGuard() {
  for (size_t i = 0; i < saved_.size(); ++i) live_[i].second.copy_(saved_[i]);
}

}  // namespace auxft::train
