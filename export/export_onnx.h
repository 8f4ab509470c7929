// `auxft export --format onnx`: a checkpoint (or an export) -> the ONNX graph
// of export/onnx_writer.h at a fixed input size, and the --check that runs
// the written file through OpenCV DNN against the source model.
#pragma once

#include <cstdint>
#include <string>

#include "export/detector.h"
#include "export/export_model.h"

namespace auxft::exporting {

struct OnnxExportSummary {
  std::string out;
  int64_t imgsz = 0;    // the graph's input side
  int64_t nc = 0;
  int64_t anchors = 0;  // A in output0 [1, 4 + nc, A]
  bool r1 = false;
  int64_t folded = 0;
  Metadata metadata;    // as written to metadata_props (imgsz = the graph's)
};

// imgsz 0: the checkpoint's. Refuses an ONNX --weights (one line: there is
// no way back from the graph) and the destinations check_export_destination refuses.
OnnxExportSummary export_onnx(const std::string& weights, const std::string& out, int64_t imgsz, bool force = false);

// Largest |ONNX - reference| of one output and the bound allowed for it:
// 1e-4 of the reference's largest |value| (at least 1e-4), the eager-vs-
// frozen parity convention (tests/export/detector_test.cpp). OpenCV and our
// runtime sum the convolutions in other orders; float32 sums of maps that
// reach ~10^2 then differ by ~10^-3 (measured: 1e-5 to 4e-5 relative). The
// class scores (in [0, 1]) are compared apart from the boxes (pixels, up to
// ~imgsz), so a score error cannot hide under the boxes' larger bound.
struct OutputDiff {
  double max = -1, bound = 0, magnitude = 0;  // max -1: not compared (absent)
  bool ok() const { return max <= bound; }
};
OutputDiff output_diff(const Tensor& got, const Tensor& want);

// On one random image (seed 0) at imgsz.
struct OnnxCheck {
  OutputDiff boxes, scores, r1, feats;  // output0 rows 0-3 and 4+, r1, p3-p5 (the worst)
  bool ok() const { return boxes.ok() && scores.ok() && r1.ok() && feats.ok(); }
};
OnnxCheck check_onnx(const std::string& onnx, Detector& reference, int64_t imgsz);

}  // namespace auxft::exporting
