// The one runtime interface for detection: an AuXFT detector (YOLOv8 and,
// when distilled, the Translator that produces R1 on the oracle's grid)
// behind either backend:
//   EagerDetector  (export/detector_eager.h)  the training graph, loaded from
//                  a training checkpoint or plain YOLOv8 weights
//   FrozenDetector (export/detector_frozen.h) the frozen runtime, loaded from
//                  an `auxft export` file (BatchNorms folded, no tape; same
//                  outputs within 1e-4)
//   OnnxDetector   (export/detector_onnx.h)   an `.onnx` file run by OpenCV DNN
//                  (fixed input size; P3-P5 when the graph outputs them)
// What callers need to size things (class count, names, feature widths, R1
// channels) is data, read once at load: no caller branches on the backend.
// Used by `auxft detect` (export/predict.h), `auxft personalize` and the
// episodic evaluation (personalize/).
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/tensor.h"

namespace auxft::exporting {

// One forward pass: decoded head output, neck maps, R1 (when asked and present).
struct DetectorOutput {
  Tensor y;                   // [1, 4 + nc, A]: xywh in input pixels, class probabilities
  std::vector<Tensor> feats;  // P3, P4, P5
  Tensor r1;                  // [1, r1_channels, H/patch, W/patch], or undefined
};

struct DetectorInfo {
  std::string path;                            // the file it was loaded from ("" when built in memory)
  std::string arch = "yolov8n";                // "yolov8n" ... "yolov8x"
  int64_t nc = 0;
  std::vector<std::string> names;              // nc entries: the file's, then class<i>
  int64_t imgsz = 640;                         // training image size (metadata), else 640
  std::array<int64_t, 3> feature_channels{};   // P3, P4, P5 widths
  int64_t r1_channels = 0;                     // Translator output channels, 0 without one
  int64_t oracle_patch = 14;                   // R1 grid = input / patch (DINOv2 ViT-S/14 and the built-in)
  std::string translator_variant = "none";
  std::map<std::string, std::string> metadata; // the file's, as read
  std::string file_kind = "a model built in memory";  // for messages: "plain YOLOv8 weights", "an ONNX model", ...
  bool fixed_input = false;                    // the graph takes only imgsz x imgsz (ONNX)
};

// Pads names with "class<i>" up to nc entries.
void fill_class_names(std::vector<std::string>& names, int64_t nc);

class Detector {
 public:
  virtual ~Detector() = default;
  Detector(const Detector&) = delete;
  Detector& operator=(const Detector&) = delete;

  // x [1, 3, H, W] float32 RGB in [0, 1], H and W multiples of 32; runs in
  // eval mode under no-grad. with_r1: also run the Translator (when present).
  virtual DetectorOutput forward(const Tensor& x, bool with_r1) = 0;
  // Parameters used at inference: the detector (+ the Translator when with_translator).
  virtual int64_t num_parameters(bool with_translator) const = 0;

  const DetectorInfo& info() const { return info_; }
  const std::string& path() const { return info_.path; }
  const std::string& arch() const { return info_.arch; }
  int64_t nc() const { return info_.nc; }
  const std::vector<std::string>& names() const { return info_.names; }
  int64_t imgsz() const { return info_.imgsz; }
  const std::array<int64_t, 3>& feature_channels() const { return info_.feature_channels; }
  bool has_translator() const { return info_.r1_channels > 0; }
  // P3-P5 in every forward (false for an ONNX graph without the p3-p5 outputs).
  bool has_features() const { return info_.feature_channels[0] > 0; }
  // One-line std::invalid_argument naming the file, what it is and what
  // `purpose` ("personalize", "--features last") needed, when it lacks that.
  void require_features(const std::string& purpose) const;
  void require_translator(const std::string& purpose) const;
  int64_t r1_channels() const { return info_.r1_channels; }
  std::array<int64_t, 2> grid(int64_t input_size) const {
    return {input_size / info_.oracle_patch, input_size / info_.oracle_patch};
  }

 protected:
  explicit Detector(DetectorInfo info) : info_(std::move(info)) {}
  DetectorInfo info_;
};

// Loads path by its content (export/model_file.h), not its extension: an
// ONNX file into an OnnxDetector; a safetensors file strictly
// (export/checkpoint_model.h: metadata checked against bounds and the
// tensors, every detector and Translator tensor present with its shape): an
// `auxft export` file (format auxft-frozen-1) into a FrozenDetector, a
// training checkpoint or YOLOv8 weights into an EagerDetector. ColMap tensors
// are ignored. Throws std::runtime_error naming the file and saying what it
// is on anything else (a .pt zip, a training state) or anything missing or
// malformed.
std::unique_ptr<Detector> load_detector(const std::string& path);

}  // namespace auxft::exporting
