// Few-shot learners (see fewshot.h).
#include "personalize/fewshot.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace auxft::personalize {
namespace {

void check_dim(int64_t& dim, const std::vector<float>& f, const char* who) {
  if (f.empty()) throw std::invalid_argument(std::string(who) + ": empty feature vector");
  if (dim < 0) dim = static_cast<int64_t>(f.size());
  if (static_cast<int64_t>(f.size()) != dim)
    throw std::invalid_argument(std::string(who) + ": vector of length " + std::to_string(f.size()) +
                                ", prototypes have " + std::to_string(dim));
}

std::vector<float> l2_normalised(const std::vector<float>& f) {
  double s = 0;
  for (float v : f) s += static_cast<double>(v) * v;
  const float n = static_cast<float>(std::sqrt(s));
  std::vector<float> out(f.size());
  // F.normalize-style guard: a zero vector stays zero.
  for (size_t i = 0; i < f.size(); ++i) out[i] = f[i] / std::max(n, 1e-12f);
  return out;
}

}  // namespace

float distance(Distance d, const float* q, const float* p, int64_t D) {
  double acc = 0, qq = 0, pp = 0;
  for (int64_t i = 0; i < D; ++i) {
    const double a = q[i], b = p[i];
    switch (d) {
      case Distance::cos: acc += a * b; qq += a * a; pp += b * b; break;
      case Distance::l1: acc += std::fabs(a - b); break;
      case Distance::l2: acc += (a - b) * (a - b); break;
    }
  }
  if (d == Distance::cos) return static_cast<float>(1.0 - acc / std::max(std::sqrt(qq) * std::sqrt(pp), 1e-8));
  return static_cast<float>(acc / static_cast<double>(D));
}

Distance parse_distance(const std::string& s) {
  if (s == "cos") return Distance::cos;
  if (s == "l1") return Distance::l1;
  if (s == "l2") return Distance::l2;
  throw std::invalid_argument("distance '" + s + "': expected cos, l1 or l2");
}

void running_mean_update(Prototype& p, const std::vector<float>& f) {
  if (p.mean.empty()) p.mean.assign(f.size(), 0.0f);
  const float n = static_cast<float>(p.count);
  for (size_t i = 0; i < f.size(); ++i) p.mean[i] = (p.mean[i] * n + f[i]) / (n + 1.0f);
  ++p.count;
}

// ---- Conditional ------------------------------------------------------------

ConditionalLearner::ConditionalLearner(bool consider_coarse, std::vector<Distance> distances)
    : consider_coarse_(consider_coarse), distances_(std::move(distances)) {
  if (distances_.empty()) throw std::invalid_argument("conditional learner: no distance");
}

const ConditionalLearner::CoarseSet* ConditionalLearner::find(int coarse) const {
  for (const auto& s : sets_)
    if (s.coarse == coarse) return &s;
  return nullptr;
}

void ConditionalLearner::add(const std::vector<float>& f, int coarse, int fine) {
  check_dim(dim_, f, "conditional learner");
  if (fine < 0) throw std::invalid_argument("conditional learner: negative fine label " + std::to_string(fine));
  CoarseSet* set = const_cast<CoarseSet*>(find(coarse));
  if (!set) {
    sets_.push_back({coarse, {}});
    set = &sets_.back();
    if (consider_coarse_) set->entries.push_back({coarse, kNoFine, 0, {}});
  }
  auto it = std::find_if(set->entries.begin(), set->entries.end(), [&](const Prototype& p) { return p.fine == fine; });
  if (it == set->entries.end()) {
    set->entries.push_back({coarse, fine, 0, {}});
    it = set->entries.end() - 1;
  }
  if (consider_coarse_) running_mean_update(set->entries.front(), f);
  running_mean_update(*it, f);
}

std::vector<float> ConditionalLearner::probabilities(const std::vector<float>& f, int coarse) const {
  const CoarseSet* set = find(coarse);
  if (!set) return {};
  if (static_cast<int64_t>(f.size()) != dim_)
    throw std::invalid_argument("conditional learner: query of length " + std::to_string(f.size()) +
                                ", prototypes have " + std::to_string(dim_));
  const size_t K = set->entries.size();
  std::vector<float> prob(K, 0.0f), logits(K);
  for (Distance m : distances_) {
    for (size_t k = 0; k < K; ++k)
      logits[k] = 1.0f / (distance(m, f.data(), set->entries[k].mean.data(), dim_) + 1e-5f);
    // softmax with the max subtracted (as torch), accumulated for the mean over m.
    const float mx = *std::max_element(logits.begin(), logits.end());
    double z = 0;
    for (size_t k = 0; k < K; ++k) z += std::exp(static_cast<double>(logits[k] - mx));
    for (size_t k = 0; k < K; ++k) prob[k] += static_cast<float>(std::exp(static_cast<double>(logits[k] - mx)) / z);
  }
  for (float& p : prob) p /= static_cast<float>(distances_.size());
  return prob;
}

int ConditionalLearner::classify(const std::vector<float>& f, int coarse) const {
  const std::vector<float> prob = probabilities(f, coarse);
  if (prob.empty()) return kNoFine;  // coarse class never enrolled
  const size_t best = static_cast<size_t>(std::max_element(prob.begin(), prob.end()) - prob.begin());
  return find(coarse)->entries[best].fine;  // kNoFine when the fallback wins
}

std::vector<Prototype> ConditionalLearner::prototypes() const {
  std::vector<Prototype> out;
  for (const auto& s : sets_) out.insert(out.end(), s.entries.begin(), s.entries.end());
  return out;
}

void ConditionalLearner::load(const std::vector<Prototype>& protos) {
  reset();
  for (const Prototype& p : protos) {
    check_dim(dim_, p.mean, "conditional learner");
    CoarseSet* set = const_cast<CoarseSet*>(find(p.coarse));
    if (!set) {
      sets_.push_back({p.coarse, {}});
      set = &sets_.back();
    }
    if (p.fine == kNoFine && !consider_coarse_) continue;  // fallbacks unused without --coarse
    set->entries.push_back(p);
  }
  // Keep the fallback first in every set, as add() builds it.
  for (auto& s : sets_)
    std::stable_partition(s.entries.begin(), s.entries.end(), [](const Prototype& p) { return p.fine == kNoFine; });
}

// ---- Flat protonets -----------------------------------------------------------

FlatProtonet::FlatProtonet(std::string name, Distance d, bool normalise, bool consider_coarse)
    : name_(std::move(name)), dist_(d), normalise_(normalise), consider_coarse_(consider_coarse) {}

Prototype& FlatProtonet::entry(int coarse, int fine) {
  for (auto& p : protos_)
    if (p.fine == fine && (fine != kNoFine || p.coarse == coarse)) return p;
  protos_.push_back({coarse, fine, 0, {}});
  return protos_.back();
}

void FlatProtonet::add(const std::vector<float>& f0, int coarse, int fine) {
  check_dim(dim_, f0, name_.c_str());
  if (fine < 0) throw std::invalid_argument(name_ + ": negative fine label " + std::to_string(fine));
  const std::vector<float> f = normalise_ ? l2_normalised(f0) : f0;
  if (consider_coarse_) running_mean_update(entry(coarse, kNoFine), f);
  running_mean_update(entry(coarse, fine), f);
}

int FlatProtonet::classify(const std::vector<float>& f0, int /*coarse*/) const {
  if (protos_.empty()) return kNoFine;
  if (static_cast<int64_t>(f0.size()) != dim_)
    throw std::invalid_argument(name_ + ": query of length " + std::to_string(f0.size()) + ", prototypes have " +
                                std::to_string(dim_));
  const std::vector<float> f = normalise_ ? l2_normalised(f0) : f0;
  size_t best = 0;
  float best_score = -1.0f;
  for (size_t k = 0; k < protos_.size(); ++k) {
    const float score = 1.0f / (distance(dist_, f.data(), protos_[k].mean.data(), dim_) + 1e-5f);
    if (score > best_score) {  // strict: the first of equal scores wins, as argmax
      best_score = score;
      best = k;
    }
  }
  return protos_[best].fine;
}

void FlatProtonet::load(const std::vector<Prototype>& protos) {
  reset();
  for (const Prototype& p : protos) {
    check_dim(dim_, p.mean, name_.c_str());
    if (p.fine == kNoFine && !consider_coarse_) continue;
    protos_.push_back(p);
  }
}

std::unique_ptr<FewShotLearner> make_learner(const std::string& name, bool consider_coarse) {
  if (name == "conditional") return std::make_unique<ConditionalLearner>(consider_coarse);
  if (name == "protonet-cos") return std::make_unique<FlatProtonet>(name, Distance::cos, false, consider_coarse);
  if (name == "protonet-l2") return std::make_unique<FlatProtonet>(name, Distance::l2, false, consider_coarse);
  if (name == "simpleshot") return std::make_unique<FlatProtonet>(name, Distance::l2, true, consider_coarse);
  throw std::invalid_argument("learner '" + name + "': expected conditional, protonet-cos, protonet-l2 or simpleshot");
}

std::vector<std::string> learner_names() { return {"conditional", "protonet-cos", "protonet-l2", "simpleshot"}; }

}  // namespace auxft::personalize
