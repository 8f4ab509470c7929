// The model being trained (spec auxft.md §2) and its loss: the YOLOv8
// detector, the Translator distilled towards the oracle features and the
// optional ColMap. The trainer knows the losses and metrics only by the names
// below: its progress bar, results.csv columns and epoch summaries are built
// from them (as ultralytics' trainer uses its model's loss_names).
// State-dict names do not collide ("model.*", "fmap*", "colmap.*").
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/tensor.h"
#include "nn/module.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "oracle/oracle.h"
#include "train/batch_source.h"
#include "train/detection_loss.h"

namespace auxft::train {

using NamedValues = std::vector<std::pair<std::string, double>>;

// One training batch's loss.
struct ModelLoss {
  Tensor total;       // the tensor to back-propagate
  NamedValues items;  // the logged values, named and ordered as loss_names()
  // The detection part of total and its target-score sum (DetectionLossResult),
  // for data-parallel training's global normalisation (train/ddp_step.cpp).
  Tensor detection;
  double target_score_sum = 0;
};

// One validation batch.
struct ModelEvaluation {
  NamedValues losses;   // as loss_names()
  NamedValues metrics;  // as metric_names()
  Tensor predictions;   // the decoded detections [B, 4 + nc, A], for NMS
};

// A validation metric of the model's own (not a detection metric).
struct ModelMetric {
  std::string name;   // results.csv's "val/<name>"
  std::string label;  // the validation table's column header
};

struct TrainingModel {
  std::shared_ptr<nn::YoloV8> yolo;
  std::shared_ptr<nn::Translator> translator;  // null without distillation
  std::shared_ptr<nn::ColMap> colmap;          // null unless --colmap
  // The online teacher (train/teacher_policy.h): run on every batch's images,
  // the augmented canvas the detector sees, instead of reading b.oracle.
  // Null with a cached teacher or without distillation.
  std::shared_ptr<oracle::Oracle> teacher;
  // Called with each batch's images and the oracle targets its loss used
  // (training: true from loss(), false from evaluate()); for tests.
  std::function<void(const Tensor& images, const Tensor& targets, bool training)> on_targets;

  // The logged loss items, in this order: the detection losses "box", "cls",
  // "dfl" (gains applied) and, with a Translator, the distillation loss
  // "distill". results.csv names them "train/<name>_loss", "val/<name>_loss".
  std::vector<std::string> loss_names() const;
  // With a Translator, "cos_sim": the mean cosine similarity between R_1 and
  // the oracle; none without (a --no-distill run logs no distillation column).
  std::vector<ModelMetric> metric_names() const;

  // Training-mode forward and loss:
  //   total = (7.5 box + 0.5 cls + 1.5 dfl)      (the reference's yo / batch)
  //         + distillation_loss(R, O)            (with a Translator)
  //         + [MSE + L1](ColMap(O), O)           (with a ColMap; logged in "distill")
  // O is teacher->compute(b.images) (float32, no gradients) with an online
  // teacher, else b.oracle. Throws std::runtime_error when distilling without either.
  ModelLoss loss(const TrainBatch& b);
  // Forward in the current mode (validation: eval mode, no gradients), the
  // detection losses, and with oracle targets (online or cached, as loss())
  // the distillation loss (without the ColMap term) and cos_sim.
  ModelEvaluation evaluate(const TrainBatch& b);

  nn::NamedTensors state_dict() const;
  void train(bool on);
  DetectionLossConfig detection_loss_config() const;  // the default gains, the detector's nc

 private:
  // The batch's oracle targets (see loss()); undefined when there are none.
  Tensor oracle_targets(const TrainBatch& b, bool training);
};

}  // namespace auxft::train
