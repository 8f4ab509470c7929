// `auxft export`: a training checkpoint -> the frozen inference file.
//
// Kept: the YOLOv8 tensors with every BatchNorm folded into its convolution
// (fold_bn.h) and the Translator convolutions that produce R1. Dropped:
// BatchNorm statistics, num_batches_tracked, the constant DFL weights
// (decoded by plain loops), ColMap, and anything of the training state
// (optimizer slots, EMA shadow live in last_state.safetensors and never get here).
// Metadata: an nn::CheckpointMeta of kind frozen ("format" = "auxft-frozen-1";
// arch, nc, names (newline-separated), imgsz, strides, translator, resample,
// oracle, source, source_sha256: nn/checkpoint_meta.h).
#pragma once

#include <map>
#include <string>

#include "export/frozen_model.h"
#include "nn/checkpoint_meta.h"

namespace auxft::exporting {

using Metadata = nn::MetadataMap;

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

// The checkpoint is checked first (checkpoint_model.h): metadata within
// bounds, every tensor loaded strictly into the model it describes, and BN
// folded from the loaded model's tensors. Throws std::runtime_error naming
// the file and the tensor or key.
ExportSummary export_safetensors(const std::string& checkpoint, const std::string& out, bool force = false);

// Refuses an --out that would destroy training work: the checkpoint itself
// (any path to the same file, hard links included; --force does not help),
// or another existing safetensors file that is not an export (a training
// checkpoint, weights, a training state) unless force. Other existing files,
// earlier exports and ONNX files included, may be replaced.
void check_export_destination(const std::string& weights, const std::string& out, bool force);

// Loads an exported file (or folds a checkpoint on the fly) into the runtime.
struct LoadedFrozen {
  FrozenModel model;
  Metadata metadata;
};
LoadedFrozen load_frozen(const std::string& path);
FrozenGraph graph_from_folded(const FoldedModel& f);

}  // namespace auxft::exporting
