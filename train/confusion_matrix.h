// The detection confusion matrix as ultralytics' ConfusionMatrix (conf 0.25,
// IoU 0.45): rows are the predicted class, columns the true class, and the
// extra last row/column is "background". Per image: detections with conf >
// 0.25 are matched to labels class-agnostically by IoU > 0.45, each detection
// to its best label and then each label to its best remaining detection; a
// matched label counts at [det class, label class], an unmatched label at
// [background, label class], an unmatched detection at [det class, background].
// Unlike 8.0.x (which skips the last step on an image where nothing matched)
// every unmatched detection counts, as later ultralytics releases do.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "train/metrics.h"

namespace auxft::train {

class ConfusionMatrix {
 public:
  explicit ConfusionMatrix(int64_t nc, double conf = 0.25, double iou = 0.45);
  // Classes outside [0, nc) are counted as background.
  void add_image(const std::vector<Prediction>& preds, const std::vector<Label>& labels);
  int64_t nc() const { return nc_; }
  // count(pred, truth), either index nc meaning background.
  int64_t count(int64_t pred, int64_t truth) const { return m_[static_cast<size_t>(pred * (nc_ + 1) + truth)]; }
  // Column-normalised (each true class sums to 1; + 1e-9 as ultralytics).
  double normalized(int64_t pred, int64_t truth) const;

 private:
  int64_t slot(int64_t cls) const { return cls >= 0 && cls < nc_ ? cls : nc_; }
  int64_t nc_;
  double conf_, iou_;
  std::vector<int64_t> m_;  // (nc + 1) x (nc + 1), row-major [pred][truth]
};

}  // namespace auxft::train
