// YOLOv8 weights files: building the right model for a safetensors file and
// the metadata we write next to a model's weights. The keys and their checks
// are the checkpoint schema's (nn/checkpoint_meta.h, docs/nn.md):
//   auxft.model  "yolov8n" ... "yolov8x"
//   auxft.nc     class count, decimal
//   auxft.names  JSON array of class names (index = class id)
//   auxft.source where the weights came from (free text)
//   format       "auxft-weights-1" (files without it load as well)
// Files without metadata (e.g. converted by hand) still load: the scale is
// read from model.0.conv.weight's width (16/32/48/64/80 for n/s/m/l/x) and nc
// from model.22.cv3.0.2.bias.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "nn/checkpoint.h"
#include "nn/safetensors.h"
#include "nn/yolo/yolov8.h"

namespace auxft::nn {

// Scale and class count of a YOLOv8 state dict (metadata first, then shapes),
// the metadata checked as CheckpointMeta::from_file does. Throws
// std::runtime_error naming the file when neither tells or the two disagree.
YoloV8Options infer_yolov8_options(const SafetensorsFile& f, const std::string& path);

struct LoadedYoloV8 {
  std::shared_ptr<YoloV8> model;
  std::map<std::string, std::string> metadata;
  std::vector<std::string> names;  // from names / auxft.names, empty if absent
};
// Builds the model the file describes and loads it (strict by default).
// Translator ("fmap*") and ColMap ("colmap.*") tensors of a training
// checkpoint are ignored.
LoadedYoloV8 load_yolov8(const std::string& path, LoadMode mode = LoadMode::strict);

// The metadata we write next to a model's weights (a CheckpointMeta of kind weights).
std::map<std::string, std::string> yolov8_metadata(const YoloV8& m, const std::vector<std::string>& names = {},
                                                   const std::string& source = "");
// parse_names_json (auxft.names): nn/checkpoint_meta.h.

}  // namespace auxft::nn
