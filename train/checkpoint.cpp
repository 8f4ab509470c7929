#include "train/checkpoint.h"

#include <cmath>
#include <stdexcept>

#include "nn/safetensors.h"

namespace auxft::train {

namespace {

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

// A checkpoint must never replace a good file with NaN weights.
void require_finite(const std::string& path, const nn::NamedTensors& tensors) {
  const std::string bad = first_non_finite(tensors);
  if (!bad.empty())
    throw std::runtime_error(path + ": not written: tensor '" + bad + "' holds NaN or Inf values");
}

}  // namespace

std::string first_non_finite(const nn::NamedTensors& tensors) {
  for (const auto& [name, t] : tensors)
    if (t.defined() && !is_finite_tensor(t)) return name;
  return "";
}

void save_model_checkpoint(const std::string& path, const nn::NamedTensors& model, const Metadata& meta) {
  require_finite(path, model);
  nn::write_safetensors(path, model, meta);
}

void save_training_state(const std::string& path, const TrainingState& state) {
  nn::NamedTensors all;
  for (const auto& [k, t] : state.model) all.emplace_back("model/" + k, t);
  for (const auto& [k, t] : state.optimizer) all.emplace_back("optim/" + k, t);
  for (const auto& [k, t] : state.ema) all.emplace_back("ema/" + k, t);
  require_finite(path, all);
  nn::write_safetensors(path, all, state.meta);
}

TrainingState load_training_state(const std::string& path) {
  // Keep float64 slots exact: read in double, the trainer converts.
  nn::SafetensorsFile f = nn::read_safetensors(path, DType::f64);
  TrainingState s;
  s.meta = f.metadata;
  for (auto& [k, t] : f.tensors) {
    if (k.rfind("model/", 0) == 0) s.model.emplace_back(k.substr(6), t);
    else if (k.rfind("optim/", 0) == 0) s.optimizer.emplace_back(k.substr(6), t);
    else if (k.rfind("ema/", 0) == 0) s.ema.emplace_back(k.substr(4), t);
    else throw std::runtime_error(path + ": unexpected tensor '" + k + "' in a training-state file");
  }
  return s;
}

const std::string& meta_str(const Metadata& m, const std::string& key, const std::string& file) {
  auto it = m.find(key);
  if (it == m.end()) throw std::runtime_error(file + ": metadata has no '" + key + "'");
  return it->second;
}

int64_t meta_int(const Metadata& m, const std::string& key, const std::string& file) {
  const std::string& v = meta_str(m, key, file);
  try {
    size_t pos = 0;
    int64_t r = std::stoll(v, &pos);
    if (pos == v.size()) return r;
  } catch (const std::exception&) {
  }
  throw std::runtime_error(file + ": metadata '" + key + "' is not an integer: '" + v + "'");
}

double meta_double(const Metadata& m, const std::string& key, const std::string& file) {
  const std::string& v = meta_str(m, key, file);
  try {
    size_t pos = 0;
    double r = std::stod(v, &pos);
    if (pos == v.size()) return r;
  } catch (const std::exception&) {
  }
  throw std::runtime_error(file + ": metadata '" + key + "' is not a number: '" + v + "'");
}

}  // namespace auxft::train
