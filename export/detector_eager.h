// The training-graph backend of Detector (export/detector.h): nn::YoloV8 in
// eval mode and, when distilled, the nn::Translator that maps P3-P5 to R1.
#pragma once

#include <memory>

#include "export/detector.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"

namespace auxft::exporting {

class EagerDetector : public Detector {
 public:
  // Switches both modules to eval mode. The widths, class count and R1
  // channels come from the modules; path, names, imgsz, the translator
  // variant and the metadata from `file` (default: an in-memory model).
  explicit EagerDetector(std::shared_ptr<nn::YoloV8> yolo, std::shared_ptr<nn::Translator> translator = nullptr,
                         DetectorInfo file = {});

  DetectorOutput forward(const Tensor& x, bool with_r1) override;
  int64_t num_parameters(bool with_translator) const override;

  nn::YoloV8& yolo() { return *yolo_; }
  nn::Translator* translator() { return translator_.get(); }  // null for a plain detector

 private:
  std::shared_ptr<nn::YoloV8> yolo_;
  std::shared_ptr<nn::Translator> translator_;
};

}  // namespace auxft::exporting
