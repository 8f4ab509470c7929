// Training checkpoints, as safetensors files written atomically:
//   weights/last_state.safetensors   the resume unit, self-contained: the
//       model ("model/<name>"), optimizer slots ("optim/<group>.<i>.<slot>"),
//       EMA shadow ("ema/<name>"), and in the metadata the epoch, step, best
//       fitness and best epoch. Written FIRST at the end of every epoch.
//   weights/last.safetensors, weights/best.safetensors   the model only: YOLOv8
//       ("model.*"), Translator ("fmap*") and ColMap ("colmap.*") tensors,
//       loadable by `auxft detect` / `auxft export` / `auxft personalize`,
//       with metadata (names, imgsz, translator variant, oracle, epoch, ...).
//       last is derived from last_state (written second, re-written from the
//       state on resume when a crash left it missing or from another epoch).
// Older runs have a last_state without "model/" tensors: their resume reads
// the model from last.safetensors and requires the two "epoch"s to agree.
// No writer here ever writes a NaN or Inf: a non-finite tensor is refused.
#pragma once

#include <map>
#include <string>
#include <utility>
#include <vector>

#include "nn/module.h"

namespace auxft::train {

using Metadata = std::map<std::string, std::string>;

// Throws std::runtime_error naming the file and the tensor when one is not finite.
void save_model_checkpoint(const std::string& path, const nn::NamedTensors& model, const Metadata& meta);

struct TrainingState {
  nn::NamedTensors model;      // without the "model/" prefix; empty in states of older runs
  nn::NamedTensors optimizer;  // without the "optim/" prefix
  nn::NamedTensors ema;        // without the "ema/" prefix
  Metadata meta;
};
// Throws std::runtime_error naming the file and the tensor when one is not finite.
void save_training_state(const std::string& path, const TrainingState& state);
// Floating tensors are read as f64 (exact for the f32 and f64 ones written).
TrainingState load_training_state(const std::string& path);

// The name of the first tensor holding a NaN or Inf, or "" when all are finite.
std::string first_non_finite(const nn::NamedTensors& tensors);

// Metadata helpers: throw naming the key and file when absent or malformed.
int64_t meta_int(const Metadata& m, const std::string& key, const std::string& file);
double meta_double(const Metadata& m, const std::string& key, const std::string& file);
const std::string& meta_str(const Metadata& m, const std::string& key, const std::string& file);

}  // namespace auxft::train
