// One validation pass's bookkeeping, shared by the trainer (Run::validate)
// and `auxft val`, so both measure the same thing: NMS on the head output,
// boxes matched in the letterboxed input's pixels (labels from the batch's
// normalised targets), DetectionMetrics for P / R / mAP, and, with plots on,
// the confusion matrix and the mosaics of the first batches; save_plots then
// writes ultralytics' validation pictures into a run folder.
#pragma once

#include <opencv2/core.hpp>

#include <filesystem>
#include <string>
#include <vector>

#include "nn/yolo/postprocess.h"
#include "train/batch_source.h"
#include "train/confusion_matrix.h"
#include "train/metrics.h"

namespace auxft::train {

struct ValidatorOptions {
  nn::NmsOptions nms;              // the trainer's: conf 0.001, iou --val-iou, --val-multi-label
  std::vector<std::string> names;  // class names (the confusion matrix has names.size() classes)
  bool plots = false;              // confusion matrix and batch mosaics
  int plot_batches = 3;            // val_batch0..2
};

// The labels of row i of a batch, xyxy in the batch's input pixels.
std::vector<Label> batch_labels(const TrainBatch& b, int64_t i);

class Validator {
 public:
  explicit Validator(ValidatorOptions opt);
  // predictions [B, 4 + nc, A] of batch b: NMS, then add_detections.
  void add_batch(const Tensor& predictions, const TrainBatch& b);
  // dets[i]: the NMS output for row i of b, in input pixels, by descending score.
  void add_detections(const std::vector<std::vector<nn::Detection>>& dets, const TrainBatch& b);

  ApResult compute() const { return metrics_.compute(); }
  int64_t num_images() const { return metrics_.num_images(); }
  // Images holding at least one label of class c (ultralytics' per-class "Images").
  int64_t images_with_class(int64_t c) const;
  const ConfusionMatrix& confusion() const { return confusion_; }
  const std::vector<std::string>& names() const { return opt_.names; }
  // PR/F1/P/R curves, confusion_matrix(_normalized).png and val_batchK_{labels,pred}.jpg.
  void save_plots(const std::filesystem::path& dir, const ApResult& r) const;

 private:
  ValidatorOptions opt_;
  DetectionMetrics metrics_;
  ConfusionMatrix confusion_;
  std::vector<int64_t> images_with_class_;
  int64_t batches_ = 0;
  std::vector<cv::Mat> label_mosaics_, pred_mosaics_;
};

}  // namespace auxft::train
