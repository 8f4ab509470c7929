// The frozen backend of Detector (export/detector.h): the graph of an
// `auxft export` file run by the interpreter (export/frozen_model.h), no tape.
#pragma once

#include "export/detector.h"
#include "export/frozen_model.h"

namespace auxft::exporting {

class FrozenDetector : public Detector {
 public:
  // The class count, widths and R1 channels come from the graph; path,
  // names, imgsz, the translator variant and the metadata from `file`.
  FrozenDetector(FrozenModel model, DetectorInfo file);

  DetectorOutput forward(const Tensor& x, bool with_r1) override;
  int64_t num_parameters(bool with_translator) const override;

  FrozenModel& model() { return model_; }

 private:
  FrozenModel model_;
};

}  // namespace auxft::exporting
