// The detector + store behind `auxft serve` (see engine.h).
#include "serve/engine.h"

#include <chrono>
#include <filesystem>
#include <stdexcept>

#include "export/predict_input.h"
#include "serve/json_errors.h"
#include "util/sha256.h"

namespace auxft::serve {
namespace {

namespace pz = personalize;
using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

pz::PrototypeStore load_store(const std::string& path) {
  return std::filesystem::exists(path) ? pz::PrototypeStore::load(path) : pz::PrototypeStore{};
}

}  // namespace

Engine::Engine(const EngineOptions& opt)
    : opt_(opt), model_(exporting::load_detector(opt.model)), model_sha256_(util::sha256_file(model_->path())) {
  pz::PrototypeStore store = load_store(opt.store);
  const bool stored = !store.instances.empty();
  std::string kind = opt.features;
  if (stored && !kind.empty() && kind != store.features)
    throw std::invalid_argument("--features " + kind + ": the store " + opt.store + " holds " + store.features +
                                " features (start with --features " + store.features + " or another --store)");
  if (stored) kind = store.features;
  if (kind.empty()) kind = model_->has_translator() ? "auxft" : "last";
  kind_ = pz::parse_feature_kind(kind);
  if (pz::needs_oracle(kind_)) throw std::invalid_argument("--features " + kind + ": the server runs no oracle");
  if (stored) pool_ = pz::parse_pool_mode(store.pool);
  features_name_ = pz::to_string(kind_);
  adopt(std::move(store));  // throws when the store's model or features do not match
  imgsz_ = personalizer_->imgsz();
  feature_dim_ = store_.dim;
}

pz::FeatureOptions Engine::feature_options() const {
  pz::FeatureOptions fo;
  fo.kind = kind_;
  fo.pool = pool_;
  return fo;
}

void Engine::adopt(pz::PrototypeStore written) {
  personalizer_.reset();  // it refers to store_
  store_ = std::move(written);
  personalizer_ = std::make_unique<pz::Personalizer>(*model_, model_sha256_, feature_options(), store_, opt_.imgsz);
}

pz::PrototypeStore Engine::update(const std::function<void(pz::PrototypeStore&)>& change) {
  pz::PrototypeStore written = pz::update_store(opt_.store, change);
  adopt(written);
  return written;
}

std::vector<pz::PersonalDetection> Engine::detect(const cv::Mat& bgr, const nn::NmsOptions& nms,
                                                  bool consider_coarse, DetectTiming& timing) {
  const std::lock_guard lock(mutex_);
  auto t0 = Clock::now();
  const exporting::NetworkInput in = exporting::prepare_input(bgr, personalizer_->input_options());
  timing.preprocess = ms_since(t0);
  t0 = Clock::now();
  std::vector<pz::PersonalDetection> dets = personalizer_->detect(in, nms, consider_coarse);
  const double total = ms_since(t0);
  timing.inference = personalizer_->last_timing().inference_ms;
  timing.nms = personalizer_->last_timing().nms_ms;
  timing.personalize = std::max(0.0, total - timing.inference - timing.nms);
  return dets;
}

pz::StoreInstance Engine::enroll(const cv::Mat& bgr, const pz::PixelBox& box, const std::string& name,
                                 std::optional<int> coarse, EnrollTiming& timing) {
  const std::lock_guard lock(mutex_);
  const auto t0 = Clock::now();
  pz::StoreInstance added;
  double features_ms = 0;
  const pz::PrototypeStore written = update([&](pz::PrototypeStore& s) {
    const pz::StoreInstance* old = s.find(name);
    if (old && coarse && *coarse != old->coarse)
      throw ApiError(409, "name: '" + name + "' is enrolled under the coarse class " + old->coarse_name +
                              ", not " + model_->names().at(static_cast<size_t>(*coarse)));
    const std::optional<int> cls = coarse ? coarse : old ? std::optional<int>(old->coarse) : std::nullopt;
    const auto tf = Clock::now();
    pz::Personalizer p(*model_, model_sha256_, feature_options(), s, opt_.imgsz);
    const exporting::NetworkInput in = exporting::prepare_input(bgr, p.input_options());
    try {
      added = p.enroll(in, box, name, cls);
    } catch (const pz::StoreError&) {
      throw;
    } catch (const std::runtime_error& e) {
      if (cls) throw;
      // The only runtime_error of a coarse-less enroll: nothing overlaps the box.
      throw ApiError(400, std::string("box: ") + e.what() + " (in the API: set \"coarse\")");
    }
    features_ms = ms_since(tf);
  });
  timing.features = features_ms;
  timing.store = std::max(0.0, ms_since(t0) - features_ms);
  const pz::StoreInstance* s = written.find(name);
  return s ? *s : added;
}

std::vector<pz::StoreInstance> Engine::instances() const {
  const std::lock_guard lock(mutex_);
  return store_.instances;
}

size_t Engine::instance_count() const {
  const std::lock_guard lock(mutex_);
  return store_.instances.size();
}

void Engine::remove(const std::string& name) {
  const std::lock_guard lock(mutex_);
  update([&](pz::PrototypeStore& s) {
    if (!s.find(name)) throw ApiError(404, "no instance named '" + name + "'");
    s.remove(name);
  });
}

void Engine::rename(const std::string& from, const std::string& to) {
  const std::lock_guard lock(mutex_);
  update([&](pz::PrototypeStore& s) {
    if (!s.find(from)) throw ApiError(404, "no instance named '" + from + "'");
    if (from != to && s.find(to)) throw ApiError(409, "to: an instance named '" + to + "' exists already");
    s.rename(from, to);
  });
}

}  // namespace auxft::serve
