// Ultralytics' one-to-one matching of labels to detections by IoU, shared by
// match_predictions (metrics.py match_predictions) and the confusion matrix
// (ConfusionMatrix.process_batch):
//   1. candidates: every (label, detection) whose IoU passes the threshold;
//   2. stable sort by descending IoU (equal IoUs keep (label, det) order);
//   3. each detection keeps its first candidate (its best label);
//   4. each label keeps one of those: the lowest-index detection (metrics,
//      np.unique over detection order) or the best-IoU one (the confusion
//      matrix re-sorts by IoU before its second np.unique).
#pragma once

#include <cstddef>
#include <vector>

namespace auxft::train {

struct IouMatch {
  size_t label = 0, det = 0;
  double iou = 0;
};

enum class IouCut { kAtLeast, kAbove };                // IoU >= threshold, IoU > threshold
enum class LabelPick { kLowestDetection, kBestIou };  // step 4 above

// iou is [labels x dets] row-major (size n_labels * n_dets). Returns the kept
// matches: each label and each detection at most once.
std::vector<IouMatch> match_by_iou(const std::vector<double>& iou, size_t n_labels, size_t n_dets, double threshold,
                                   IouCut cut, LabelPick pick);

}  // namespace auxft::train
