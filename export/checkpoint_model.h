// Loading a checkpoint (nn/checkpoint.h: a training checkpoint, a plain
// YOLOv8 weights file or an `auxft export` file) into the model it
// describes. Shared by export and the eager Detector (export/detector_eager.h)
// that detect, personalize and the evaluation use.
//
// Metadata is checked against fixed bounds and against the tensors before
// anything is sized from it: a class count decides the Detect head's widths,
// a names index the size of the names list, so "nc = 10^12" would otherwise
// be a std::bad_alloc instead of an error naming the file. The tensors are
// then loaded into the model the metadata describes with LoadMode::strict,
// so every shape is checked (the error names the tensor, expected and found).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "nn/checkpoint.h"
#include "nn/safetensors.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"

namespace auxft::exporting {

// Bounds on what a checkpoint's metadata may ask for (the schema's: nn/checkpoint_keys.h).
inline constexpr int64_t kMaxClasses = nn::ckpt::kMaxClasses;
inline constexpr int64_t kMaxImageSize = nn::ckpt::kMaxImageSize;

// A checkpoint's metadata, checked: nn::CheckpointMeta::from_file (throws
// std::runtime_error "<path>: metadata <key> '<value>' ..." on a value out of
// bounds, malformed, or disagreeing with the tensors: nc vs
// model.22.cv3.0.2.bias, arch vs model.0.conv.weight, more names than nc).
// A compact view for the loaders here; new code reads nn::CheckpointMeta
// (nn::Checkpoint::load) directly.
struct CheckpointInfo {
  char scale = 'n';
  int64_t nc = 0;
  std::vector<std::string> names;  // as the file lists them: at most nc, possibly none
  int64_t imgsz = 0;               // 0 when the file does not say
  std::string translator = "none"; // the variant, "none" without fmap* tensors
  nn::ResampleRule resample = nn::ResampleRule::reference;
  bool frozen = false;             // an `auxft export` file (format auxft-frozen-1)
};
CheckpointInfo checkpoint_info(const nn::SafetensorsFile& f, const std::string& path);
CheckpointInfo checkpoint_info(const nn::CheckpointMeta& meta);

// The training graph of a (non-frozen) checkpoint, loaded strictly: every
// detector ("model.*") and Translator ("fmap*") tensor present with the
// model's shape; ColMap ("colmap.*") tensors are ignored.
struct CheckpointModel {
  std::shared_ptr<nn::YoloV8> yolo;
  std::shared_ptr<nn::Translator> translator;  // null for a plain detector
  nn::CheckpointMeta meta;
};
CheckpointModel load_checkpoint_model(const nn::Checkpoint& ckpt, const std::string& path);
CheckpointModel load_checkpoint_model(const nn::SafetensorsFile& f, const std::string& path);

// The tensors `auxft export` writes for the model the info describes, with
// their shapes (BatchNorms folded, num_batches_tracked and DFL dropped).
std::map<std::string, Shape> expected_frozen_shapes(const nn::CheckpointMeta& meta);

// Throws std::runtime_error naming the file and every missing, unexpected or
// wrong-shaped tensor when an exported file's tensors are not exactly those.
void check_frozen_tensors(const nn::Checkpoint& ckpt, const std::string& path);

}  // namespace auxft::exporting
