// An AuXFT model as `auxft train` writes it (train/checkpoint.h): the YOLOv8
// detector ("model.*") and, when distilled, the Translator ("fmap*") that
// produces R1 on the oracle's grid. Plain YOLOv8 weights (nn/yolo/yolov8_io.h
// files, "auxft.*" metadata) load too, without a Translator. ColMap tensors
// are ignored (visualisation only). An `auxft export` file (format
// "auxft-frozen-1") loads into the frozen runtime (export/frozen_model.h):
// same outputs within 1e-4, BatchNorms folded, no tape.
#pragma once

#include <array>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "export/frozen_model.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"

namespace auxft::personalize {

// One forward pass: decoded head output, neck maps, R1 (when asked and present).
struct ModelPass {
  Tensor y;                   // [1, 4 + nc, A]
  std::vector<Tensor> feats;  // P3, P4, P5
  Tensor r1;
};

struct AuxftModel {
  std::string path;
  // Training-graph backend (checkpoints) ...
  std::shared_ptr<nn::YoloV8> yolo;
  std::shared_ptr<nn::Translator> translator;  // null for a plain detector
  // ... or the frozen runtime (exported files); exactly one of yolo / frozen is set.
  std::shared_ptr<exporting::FrozenModel> frozen;
  std::vector<std::string> names;              // detector (coarse) class names
  std::map<std::string, std::string> metadata;
  int64_t imgsz = 640;                         // training image size (metadata), else 640
  int64_t oracle_patch = 14;                   // R1 grid = imgsz / patch (DINOv2 ViT-S/14 and the built-in)
  std::string translator_variant = "none";

  std::array<int64_t, 2> grid(int64_t input_size) const {
    return {input_size / oracle_patch, input_size / oracle_patch};
  }
  // Parameter count of the detector (+ Translator when with_translator).
  int64_t num_parameters(bool with_translator) const;
  int64_t nc() const;
  std::array<int64_t, 3> feature_channels() const;
  bool has_translator() const;
  int64_t r1_channels() const;  // 0 without a Translator
  // x [1, 3, S, S]; under no-grad.
  ModelPass forward(const Tensor& x, bool with_r1);
};

// Loads path strictly (every detector and Translator tensor must match).
// Throws std::runtime_error naming the file on anything missing or malformed.
AuxftModel load_auxft_model(const std::string& path);

}  // namespace auxft::personalize
