// Model files and training states (see checkpoint.h).
#include "nn/checkpoint.h"

#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "nn/checkpoint_read.h"

namespace auxft::nn {
namespace {

using namespace ckpt;
using ckpt_read::bad_key;
using ckpt_read::MetaReader;

template <typename T>
bool all_finite(const T* p, int64_t n) {
  for (int64_t i = 0; i < n; ++i)
    if (!std::isfinite(p[i])) return false;
  return true;
}

bool is_finite_tensor(const Tensor& t) {
  if (t.dtype() == DType::i64) return true;
  const Tensor c = t.is_contiguous() ? t : t.contiguous_copy();
  return c.dtype() == DType::f32 ? all_finite(c.data<float>(), c.numel()) : all_finite(c.data<double>(), c.numel());
}

NamedTensors with_prefix(const NamedTensors& tensors, const char* prefix, bool strip) {
  NamedTensors out;
  for (const auto& [k, t] : tensors)
    if (has_prefix(k, prefix)) out.emplace_back(strip ? strip_prefix(k, prefix) : k, t);
  return out;
}

std::string g17(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

int64_t any_int(const MetaReader& r, const char* key) {
  return r.bounded_int(key, INT64_MIN, INT64_MAX);
}

}  // namespace

std::string first_non_finite(const NamedTensors& tensors) {
  for (const auto& [name, t] : tensors)
    if (t.defined() && !is_finite_tensor(t)) return name;
  return "";
}

// A checkpoint must never replace a good file with NaN weights.
void write_finite_safetensors(const std::string& path, const NamedTensors& tensors, const MetadataMap& metadata) {
  const std::string bad = first_non_finite(tensors);
  if (!bad.empty()) throw std::runtime_error(path + ": not written: tensor '" + bad + "' holds NaN or Inf values");
  write_safetensors(path, tensors, metadata);
}

// --- Checkpoint ---

Checkpoint Checkpoint::load(const std::string& path) { return from_file(read_safetensors(path), path); }

Checkpoint Checkpoint::from_file(SafetensorsFile f, const std::string& path) {
  Checkpoint c;
  c.meta = CheckpointMeta::from_file(f, path);
  c.tensors = std::move(f.tensors);
  return c;
}

void Checkpoint::save(const std::string& path) const { write_finite_safetensors(path, tensors, meta.to_map()); }

NamedTensors Checkpoint::detector_tensors() const { return with_prefix(tensors, kDetectorPrefix, false); }
NamedTensors Checkpoint::translator_tensors() const { return with_prefix(tensors, kTranslatorPrefix, false); }
NamedTensors Checkpoint::colmap_tensors() const { return with_prefix(tensors, kColMapPrefix, true); }

// --- TrainingState ---

TrainingStateMeta TrainingStateMeta::from_map(const MetadataMap& m, const std::string& path) {
  const MetaReader r{m, path};
  TrainingStateMeta s;
  s.version = 1;  // older runs wrote no format
  if (const std::string* f = r.find(kFormat)) {
    const std::string stem = std::string(kTrainingStateFormat) + "-";
    int64_t v = 0;
    if (f->rfind(stem, 0) != 0 || !ckpt_read::parse_bounded(f->substr(stem.size()), 1, kTrainingStateVersion, v))
      bad_key(path, kFormat, *f, "is not a training-state format this build reads (" + stem + "1 ... " + stem +
                                     std::to_string(kTrainingStateVersion) + ")");
    s.version = static_cast<int>(v);
  }
  s.epoch = r.bounded_int(kEpoch, 0, INT64_MAX);
  s.step = r.bounded_int(kStep, 0, INT64_MAX);
  s.best_fitness = r.parsed(kBestFitness, [](const std::string& v) {
    size_t pos = 0;
    const double d = std::stod(v, &pos);
    if (pos != v.size()) throw std::invalid_argument("is not a number");
    return d;
  });
  if (r.find(kBestEpoch)) s.best_epoch = any_int(r, kBestEpoch);
  if (r.find(kEmaUpdates)) s.ema_updates = r.bounded_int(kEmaUpdates, 0, INT64_MAX);
  if (r.find(kEpochs)) s.epochs = r.bounded_int(kEpochs, 0, INT64_MAX);
  return s;
}

MetadataMap TrainingStateMeta::to_map() const {
  MetadataMap m;
  m[kFormat] = format_name(CheckpointKind::training_state, current_version(CheckpointKind::training_state));
  m[kEpoch] = std::to_string(epoch);
  m[kStep] = std::to_string(step);
  m[kBestFitness] = g17(best_fitness);
  m[kBestEpoch] = std::to_string(best_epoch);
  m[kEmaUpdates] = std::to_string(ema_updates);
  m[kEpochs] = std::to_string(epochs);
  return m;
}

TrainingState TrainingState::load(const std::string& path) {
  // Keep float64 slots exact: read in double, the trainer converts.
  SafetensorsFile f = read_safetensors(path, DType::f64);
  TrainingState s;
  s.meta = TrainingStateMeta::from_map(f.metadata, path);
  for (auto& [k, t] : f.tensors) {
    if (has_prefix(k, kStateModelPrefix)) s.model.emplace_back(strip_prefix(k, kStateModelPrefix), t);
    else if (has_prefix(k, kStateOptimPrefix)) s.optimizer.emplace_back(strip_prefix(k, kStateOptimPrefix), t);
    else if (has_prefix(k, kStateEmaPrefix)) s.ema.emplace_back(strip_prefix(k, kStateEmaPrefix), t);
    else throw std::runtime_error(path + ": unexpected tensor '" + k + "' in a training-state file");
  }
  return s;
}

void TrainingState::save(const std::string& path) const {
  NamedTensors all;
  for (const auto& [k, t] : model) all.emplace_back(kStateModelPrefix + k, t);
  for (const auto& [k, t] : optimizer) all.emplace_back(kStateOptimPrefix + k, t);
  for (const auto& [k, t] : ema) all.emplace_back(kStateEmaPrefix + k, t);
  write_finite_safetensors(path, all, meta.to_map());
}

}  // namespace auxft::nn
