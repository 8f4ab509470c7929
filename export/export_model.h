// `auxft export`: a training checkpoint -> the frozen inference file.
//
// Kept: the YOLOv8 tensors with every BatchNorm folded into its convolution
// (fold_bn.h) and the Translator convolutions that produce R1. Dropped:
// BatchNorm statistics, num_batches_tracked, the constant DFL weights
// (decoded by plain loops), ColMap, and anything of the training state
// (optimizer slots, EMA shadow live in last_state.safetensors and never get here).
// Metadata ("format" = "auxft-frozen-1"): arch, nc, names (newline-separated),
// imgsz, strides, translator, resample, oracle, source, source_sha256.
#pragma once

#include <map>
#include <string>

#include "export/frozen_model.h"

namespace auxft::exporting {

using Metadata = std::map<std::string, std::string>;

struct ExportSummary {
  std::string out;
  int64_t parameters = 0;
  int64_t tensors = 0;
  int64_t folded = 0;  // BatchNorms folded
  Metadata metadata;
};

// Folded tensors + metadata of a checkpoint (also what the ONNX path would use).
struct FoldedModel {
  nn::NamedTensors tensors;
  Metadata metadata;
  int64_t folded = 0;
};
FoldedModel fold_checkpoint(const std::string& checkpoint);

ExportSummary export_safetensors(const std::string& checkpoint, const std::string& out);

// Loads an exported file (or folds a checkpoint on the fly) into the runtime.
struct LoadedFrozen {
  FrozenModel model;
  Metadata metadata;
};
LoadedFrozen load_frozen(const std::string& path);
FrozenGraph graph_from_folded(const FoldedModel& f);

}  // namespace auxft::exporting
