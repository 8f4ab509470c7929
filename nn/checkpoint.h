// One checkpoint schema for every file a model lives in (keys and prefixes:
// nn/checkpoint_keys.h; model metadata: nn/checkpoint_meta.h):
//   Checkpoint     a model file: plain YOLOv8 weights, a training checkpoint
//                  (weights/last|best.safetensors) or an `auxft export` file.
//                  Tensors: YOLOv8 ("model.*"), Translator ("fmap*"), ColMap
//                  ("colmap.*"; training checkpoints only).
//   TrainingState  weights/last_state.safetensors, the resume unit: the model
//                  ("model/<name>"), optimizer slots ("optim/<group>.<i>.<slot>"),
//                  EMA shadow ("ema/<name>"), and the epoch, step, best fitness
//                  and best epoch ("auxft-train-state-2"). States of older runs
//                  have no "format", no best_epoch and no "model/" tensors
//                  (their resume reads the model from last.safetensors).
// Saving is atomic (nn/safetensors.h) and never writes a NaN or Inf: a
// non-finite tensor is refused, naming the file and the tensor.
#pragma once

#include <string>

#include "nn/checkpoint_meta.h"
#include "nn/module.h"

namespace auxft::nn {

struct Checkpoint {
  CheckpointMeta meta;
  NamedTensors tensors;  // in file order

  // Reads and checks the file: CheckpointMeta::from_file (metadata against
  // bounds and the tensors). Refuses a training state, naming the file.
  static Checkpoint load(const std::string& path);
  static Checkpoint from_file(SafetensorsFile f, const std::string& path);
  // meta.to_map() with the tensors; throws std::runtime_error when one is not finite.
  void save(const std::string& path) const;

  NamedTensors detector_tensors() const;    // "model.*"
  NamedTensors translator_tensors() const;  // "fmap*"
  NamedTensors colmap_tensors() const;      // "colmap.*", without the prefix
};

struct TrainingStateMeta {
  int version = ckpt::kTrainingStateVersion;  // 1: an older run's state (no "format")
  int64_t epoch = 0;
  int64_t step = 0;
  double best_fitness = -1;
  int64_t best_epoch = -1;   // -1: not recorded (older states)
  int64_t ema_updates = -1;  // -1: not recorded
  int64_t epochs = -1;       // the run's --epochs; -1: not recorded

  // Requires epoch, step and best_fitness; an unknown format is refused.
  static TrainingStateMeta from_map(const MetadataMap& m, const std::string& path);
  MetadataMap to_map() const;  // the current version; best_fitness with %.17g: it round-trips
};

struct TrainingState {
  TrainingStateMeta meta;
  NamedTensors model;      // without the "model/" prefix; empty in states of older runs
  NamedTensors optimizer;  // without the "optim/" prefix
  NamedTensors ema;        // without the "ema/" prefix

  // Floating tensors are read as f64 (exact for the f32 and f64 ones written).
  static TrainingState load(const std::string& path);
  void save(const std::string& path) const;
};

// The name of the first tensor holding a NaN or Inf, or "" when all are finite.
std::string first_non_finite(const NamedTensors& tensors);
// write_safetensors(path, tensors, metadata) unless a tensor is not finite
// (std::runtime_error "<path>: not written: tensor '<name>' holds NaN or Inf values").
void write_finite_safetensors(const std::string& path, const NamedTensors& tensors, const MetadataMap& metadata);

}  // namespace auxft::nn
