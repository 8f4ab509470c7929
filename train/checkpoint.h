// The trainer's checkpoint files, in the one schema of nn/checkpoint.h:
//   weights/last_state.safetensors   nn::TrainingState, the resume unit,
//       self-contained. Written FIRST at the end of every epoch.
//   weights/last.safetensors, weights/best.safetensors   nn::Checkpoint of
//       kind trained: the model only, loadable by `auxft detect` /
//       `auxft export` / `auxft personalize`. last is derived from last_state
//       (written second, re-written from the state on resume when a crash
//       left it missing or from another epoch).
// Older runs have a last_state without "model/" tensors: their resume reads
// the model from last.safetensors and requires the two "epoch"s to agree.
// No writer here ever writes a NaN or Inf: a non-finite tensor is refused.
#pragma once

#include <string>

#include "nn/checkpoint.h"

namespace auxft::train {

using Metadata = nn::MetadataMap;
using nn::first_non_finite;
using nn::TrainingState;

// A model file with the given metadata as it stands (tests write files of
// older layouts with it); throws std::runtime_error naming the file and the
// tensor when one is not finite. The trainer writes nn::Checkpoint::save.
inline void save_model_checkpoint(const std::string& path, const nn::NamedTensors& model, const Metadata& meta) {
  nn::write_finite_safetensors(path, model, meta);
}

}  // namespace auxft::train
