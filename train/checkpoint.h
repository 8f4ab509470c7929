// Training checkpoints, as safetensors files written atomically:
//   weights/last.safetensors, weights/best.safetensors   the model: YOLOv8
//       ("model.*"), Translator ("fmap*") and ColMap ("colmap.*") tensors,
//       loadable by `auxft detect` / `auxft export`, with metadata (names,
//       imgsz, translator variant, oracle, epoch, ...);
//   weights/last_state.safetensors   what only --resume needs: optimizer
//       slots ("optim/<group>.<i>.<slot>"), EMA shadow ("ema/<name>"), and in
//       the metadata the epoch, step, best fitness and the trainer's RNG state.
// Both files of a pair carry the same "epoch" so a crash between the two
// writes is detected on resume.
#pragma once

#include <map>
#include <string>
#include <utility>
#include <vector>

#include "nn/module.h"

namespace auxft::train {

using Metadata = std::map<std::string, std::string>;

void save_model_checkpoint(const std::string& path, const nn::NamedTensors& model, const Metadata& meta);

struct TrainingState {
  nn::NamedTensors optimizer;  // without the "optim/" prefix
  nn::NamedTensors ema;        // without the "ema/" prefix
  Metadata meta;
};
void save_training_state(const std::string& path, const TrainingState& state);
TrainingState load_training_state(const std::string& path);

// Metadata helpers: throw naming the key and file when absent or malformed.
int64_t meta_int(const Metadata& m, const std::string& key, const std::string& file);
double meta_double(const Metadata& m, const std::string& key, const std::string& file);
const std::string& meta_str(const Metadata& m, const std::string& key, const std::string& file);

}  // namespace auxft::train
