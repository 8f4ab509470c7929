// Reading a checkpoint before anything trusts it: a training checkpoint
// (train/checkpoint.h), a plain YOLOv8 weights file (nn/yolo/yolov8_io.h) or
// an `auxft export` file. Shared by export, detect-style loading and
// personalize (personalize/auxft_model.h).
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

#include "nn/safetensors.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"

namespace auxft::exporting {

// Bounds on what a checkpoint's metadata may ask for.
inline constexpr int64_t kMaxClasses = 10000;
inline constexpr int64_t kMaxImageSize = 8192;

// A checkpoint's metadata, checked. Throws std::runtime_error
// "<path>: metadata <key> '<value>' ..." on a value out of bounds, malformed,
// or disagreeing with the tensors (nc vs model.22.cv3.0.2.bias, arch vs
// model.0.conv.weight, more names than nc).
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

// The training graph of a (non-frozen) checkpoint, loaded strictly: every
// detector ("model.*") and Translator ("fmap*") tensor present with the
// model's shape; ColMap ("colmap.*") tensors are ignored.
struct CheckpointModel {
  std::shared_ptr<nn::YoloV8> yolo;
  std::shared_ptr<nn::Translator> translator;  // null for a plain detector
  CheckpointInfo info;
};
CheckpointModel load_checkpoint_model(const nn::SafetensorsFile& f, const std::string& path);

// The tensors `auxft export` writes for the model the info describes, with
// their shapes (BatchNorms folded, num_batches_tracked and DFL dropped).
std::map<std::string, Shape> expected_frozen_shapes(const CheckpointInfo& info);

// Throws std::runtime_error naming the file and every missing, unexpected or
// wrong-shaped tensor when an exported file's tensors are not exactly those.
void check_frozen_tensors(const nn::SafetensorsFile& f, const CheckpointInfo& info, const std::string& path);

}  // namespace auxft::exporting
