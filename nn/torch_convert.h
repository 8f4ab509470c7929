// `auxft convert`: a PyTorch checkpoint to the safetensors file that
// scripts/convert_ultralytics.py or scripts/convert_dinov2.py writes from it
// (same tensors, names, order, float32/int64 values and __metadata__), read
// through nn/torch_checkpoint.h, so no Python is needed.
//   yolo:   an ultralytics checkpoint dict ('ema' when it holds a model, else
//           'model'; its names and yaml scale), a pickled DetectionModel, or a
//           plain state dict; the detection head is required, seg/pose refused.
//   dinov2: a ViT-S/14 state dict (torch-hub or Hugging Face names, wrappers
//           'model'/'state_dict'/'teacher' and prefixes 'dinov2.', 'module.',
//           'backbone.' removed), every shape checked.
// Errors are std::runtime_error naming the file.
#pragma once

#include <map>
#include <string>

#include "nn/module.h"

namespace auxft::nn {

enum class TorchModelKind { automatic, yolo, dinov2 };

struct ConvertedCheckpoint {
  TorchModelKind kind = TorchModelKind::yolo;
  NamedTensors tensors;
  std::map<std::string, std::string> metadata;
  std::string summary;  // one line: what was found
};

// scale: 'n'...'x' or 0 (read from the checkpoint's yaml or the file name).
ConvertedCheckpoint convert_torch_checkpoint(const std::string& path, TorchModelKind kind, char scale = 0);

// json.dumps(list) as Python writes it (", " separators, non-ASCII as \uXXXX),
// so auxft.names matches the Python converter byte for byte.
std::string python_json_list(const std::vector<std::string>& items);

}  // namespace auxft::nn
