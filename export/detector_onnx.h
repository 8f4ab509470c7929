// The ONNX backend of Detector (export/detector.h): an `.onnx` file run by
// OpenCV DNN (cv::dnn::readNetFromONNX), the runtime a deployment would use.
// Everything the callers size from comes from the file: the class count from
// output0 [1, 4 + nc, A], the image size from the fixed input images
// [1, 3, H, W], names / arch / translator from metadata_props (ours, or
// ultralytics' names dict), the feature widths from the p3 / p4 / p5 outputs
// and the R1 channels from r1, when the graph has them (export/onnx_writer.h).
// A graph without p3-p5 (an older export, ultralytics') detects, but
// feature_channels() is {0, 0, 0} and require_features() refuses, naming the
// missing outputs.
#pragma once

#include <memory>
#include <string>

#include "export/detector.h"

namespace auxft::exporting {

class OnnxDetector : public Detector {
 public:
  // Throws std::runtime_error "<path>: ..." when OpenCV cannot read the graph
  // or it lacks images / output0.
  static std::unique_ptr<OnnxDetector> load(const std::string& path);
  ~OnnxDetector() override;

  // x must have the graph's fixed input shape (std::invalid_argument otherwise).
  DetectorOutput forward(const Tensor& x, bool with_r1) override;
  int64_t num_parameters(bool with_translator) const override;

 struct Impl;  // the OpenCV network and what the file said about its outputs

 private:
  OnnxDetector(DetectorInfo info, std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace auxft::exporting
