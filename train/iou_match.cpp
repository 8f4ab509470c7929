#include "train/iou_match.h"

#include <algorithm>

namespace auxft::train {
namespace {

std::vector<IouMatch> candidates(const std::vector<double>& iou, size_t n_labels, size_t n_dets, double threshold,
                                 IouCut cut) {
  std::vector<IouMatch> pairs;
  for (size_t l = 0; l < n_labels; ++l)
    for (size_t d = 0; d < n_dets; ++d) {
      const double v = iou[l * n_dets + d];
      if (cut == IouCut::kAtLeast ? v >= threshold : v > threshold) pairs.push_back({l, d, v});
    }
  return pairs;
}

// The first match per detection (key &IouMatch::det) or per label, in the order given.
std::vector<IouMatch> first_match_per(const std::vector<IouMatch>& ordered, size_t IouMatch::*key, size_t n) {
  std::vector<IouMatch> kept;
  std::vector<bool> seen(n, false);
  for (const IouMatch& m : ordered)
    if (!seen[m.*key]) {
      seen[m.*key] = true;
      kept.push_back(m);
    }
  return kept;
}

}  // namespace

std::vector<IouMatch> match_by_iou(const std::vector<double>& iou, size_t n_labels, size_t n_dets, double threshold,
                                   IouCut cut, LabelPick pick) {
  std::vector<IouMatch> pairs = candidates(iou, n_labels, n_dets, threshold, cut);
  std::stable_sort(pairs.begin(), pairs.end(), [](const IouMatch& a, const IouMatch& b) { return a.iou > b.iou; });
  // Each detection's best label; still IoU-descending.
  std::vector<IouMatch> per_det = first_match_per(pairs, &IouMatch::det, n_dets);
  if (pick == LabelPick::kLowestDetection)
    std::sort(per_det.begin(), per_det.end(), [](const IouMatch& a, const IouMatch& b) { return a.det < b.det; });
  return first_match_per(per_det, &IouMatch::label, n_labels);
}

}  // namespace auxft::train
