#include "train/confusion_matrix.h"

#include <algorithm>

namespace auxft::train {

ConfusionMatrix::ConfusionMatrix(int64_t nc, double conf, double iou)
    : nc_(nc), conf_(conf), iou_(iou), m_(static_cast<size_t>((nc + 1) * (nc + 1)), 0) {}

double ConfusionMatrix::normalized(int64_t pred, int64_t truth) const {
  double column = 0;
  for (int64_t p = 0; p <= nc_; ++p) column += static_cast<double>(count(p, truth));
  return static_cast<double>(count(pred, truth)) / (column + 1e-9);
}

void ConfusionMatrix::add_image(const std::vector<Prediction>& all_preds, const std::vector<Label>& labels) {
  std::vector<Prediction> preds;
  for (const Prediction& p : all_preds)
    if (p.conf > conf_) preds.push_back(p);
  struct Pair { size_t label, det; double iou; };
  std::vector<Pair> pairs;
  for (size_t l = 0; l < labels.size(); ++l)
    for (size_t d = 0; d < preds.size(); ++d) {
      const double v = box_iou(labels[l].box, preds[d].box);
      if (v > iou_) pairs.push_back({l, d, v});
    }
  // Best label per detection, then best detection per label (both by IoU).
  auto by_iou = [](const Pair& a, const Pair& b) { return a.iou > b.iou; };
  std::stable_sort(pairs.begin(), pairs.end(), by_iou);
  std::vector<Pair> per_det;
  std::vector<bool> det_seen(preds.size(), false);
  for (const Pair& p : pairs)
    if (!det_seen[p.det]) {
      det_seen[p.det] = true;
      per_det.push_back(p);
    }
  std::vector<int64_t> label_match(labels.size(), -1);
  std::vector<bool> det_matched(preds.size(), false);
  for (const Pair& p : per_det)  // still IoU-descending
    if (label_match[p.label] < 0) {
      label_match[p.label] = static_cast<int64_t>(p.det);
      det_matched[p.det] = true;
    }
  auto at = [&](int64_t pred, int64_t truth) -> int64_t& { return m_[static_cast<size_t>(pred * (nc_ + 1) + truth)]; };
  for (size_t l = 0; l < labels.size(); ++l)
    at(label_match[l] >= 0 ? slot(preds[label_match[l]].cls) : nc_, slot(labels[l].cls)) += 1;
  for (size_t d = 0; d < preds.size(); ++d)
    if (!det_matched[d]) at(slot(preds[d].cls), nc_) += 1;
}

}  // namespace auxft::train
