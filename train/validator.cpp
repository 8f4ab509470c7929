#include "train/validator.h"

#include <algorithm>
#include <set>

#include "train/plot_batches.h"
#include "train/plot_canvas.h"
#include "train/plot_confusion.h"
#include "train/plot_curves.h"

namespace auxft::train {

std::vector<Label> batch_labels(const TrainBatch& b, int64_t i) {
  const double S = static_cast<double>(b.images.size(2)), W = static_cast<double>(b.images.size(3));
  std::vector<Label> labels;
  for (const TargetBox& t : b.targets)
    if (t.batch_index == i)
      labels.push_back({{(t.cx - t.w / 2) * W, (t.cy - t.h / 2) * S, (t.cx + t.w / 2) * W, (t.cy + t.h / 2) * S}, t.cls});
  return labels;
}

Validator::Validator(ValidatorOptions opt)
    : opt_(std::move(opt)), confusion_(static_cast<int64_t>(opt_.names.size())) {}

void Validator::add_batch(const Tensor& predictions, const TrainBatch& b) {
  add_detections(nn::non_max_suppression(predictions, opt_.nms), b);
}

int64_t Validator::images_with_class(int64_t c) const {
  return c >= 0 && c < static_cast<int64_t>(images_with_class_.size()) ? images_with_class_[c] : 0;
}

void Validator::add_detections(const std::vector<std::vector<nn::Detection>>& dets, const TrainBatch& b) {
  std::vector<std::vector<DrawnBox>> label_boxes, pred_boxes;
  for (size_t i = 0; i < dets.size(); ++i) {
    std::vector<Prediction> preds;
    for (const auto& d : dets[i]) preds.push_back({{d.x1, d.y1, d.x2, d.y2}, d.conf, d.cls});
    const std::vector<Label> labels = batch_labels(b, static_cast<int64_t>(i));
    metrics_.add_image(preds, labels);
    std::set<int64_t> present;
    for (const Label& l : labels) present.insert(l.cls);
    for (int64_t c : present) {
      if (c >= static_cast<int64_t>(images_with_class_.size())) images_with_class_.resize(c + 1, 0);
      if (c >= 0) ++images_with_class_[c];
    }
    if (!opt_.plots) continue;
    confusion_.add_image(preds, labels);
    label_boxes.emplace_back();
    for (const Label& l : labels) label_boxes.back().push_back({l.box.x1, l.box.y1, l.box.x2, l.box.y2, l.cls, -1});
    pred_boxes.emplace_back();
    for (const Prediction& p : preds)
      if (p.conf > 0.25) pred_boxes.back().push_back({p.box.x1, p.box.y1, p.box.x2, p.box.y2, p.cls, p.conf});
  }
  if (opt_.plots && batches_ < opt_.plot_batches) {
    label_mosaics_.push_back(batch_mosaic(b.images, label_boxes, b.paths, opt_.names));
    pred_mosaics_.push_back(batch_mosaic(b.images, pred_boxes, b.paths, opt_.names));
  }
  ++batches_;
}

void Validator::save_plots(const std::filesystem::path& dir, const ApResult& r) const {
  plot_curves(dir, r, opt_.names);
  plot_confusion_matrix(dir / "confusion_matrix.png", confusion_, opt_.names, false);
  plot_confusion_matrix(dir / "confusion_matrix_normalized.png", confusion_, opt_.names, true);
  for (size_t k = 0; k < label_mosaics_.size(); ++k) {
    const std::string stem = "val_batch" + std::to_string(k);
    plotting::save_image((dir / (stem + "_labels.jpg")).string(), label_mosaics_[k]);
    plotting::save_image((dir / (stem + "_pred.jpg")).string(), pred_mosaics_[k]);
  }
}

}  // namespace auxft::train
