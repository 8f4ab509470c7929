#include "train/confusion_matrix.h"

#include "train/iou_match.h"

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
  // Class-agnostic IoU [labels x detections].
  std::vector<double> iou(labels.size() * preds.size());
  for (size_t l = 0; l < labels.size(); ++l)
    for (size_t d = 0; d < preds.size(); ++d) iou[l * preds.size() + d] = box_iou(labels[l].box, preds[d].box);
  std::vector<int64_t> label_match(labels.size(), -1);
  std::vector<bool> det_matched(preds.size(), false);
  for (const IouMatch& m : match_by_iou(iou, labels.size(), preds.size(), iou_, IouCut::kAbove, LabelPick::kBestIou)) {
    label_match[m.label] = static_cast<int64_t>(m.det);
    det_matched[m.det] = true;
  }
  auto at = [&](int64_t pred, int64_t truth) -> int64_t& { return m_[static_cast<size_t>(pred * (nc_ + 1) + truth)]; };
  for (size_t l = 0; l < labels.size(); ++l)
    at(label_match[l] >= 0 ? slot(preds[label_match[l]].cls) : nc_, slot(labels[l].cls)) += 1;
  for (size_t d = 0; d < preds.size(); ++d)
    if (!det_matched[d]) at(slot(preds[d].cls), nc_) += 1;
}

}  // namespace auxft::train
