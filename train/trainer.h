// The AuXFT trainer: YOLOv8 detection training with the Translator distilled
// towards cached oracle features (spec auxft.md §2), in the ultralytics run
// layout (args.yaml, results.csv, results.png, weights/{last,best}.safetensors).
//
// Per iteration: the model's loss (train/training_model.h: detection, as the
// reference yo / B, + distillation sum_i [MSE + L1](R_i, O) + optional ColMap),
// then backward, optional gradient clipping (--grad-clip; off, as the
// reference), Adam(0.937, 0.999) with
// warmup + cosine lr and weight decay scaled with lr, and the reference's
// 0.6/0.4 blend EMA every 10 steps (or ultralytics' ModelEMA, or none).
// --train-only head|translator trains a subset (train/trainable_subset.h).
// Resume continues bit for bit from the last completed epoch with the run's
// own options (args.yaml); a NaN or Inf loss (or non-finite weights) stops
// training and keeps the last good checkpoint: nothing non-finite is ever
// written (docs/train.md, "Checkpoints and resume").
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "train/detection_loss.h"
#include "train/train_options.h"  // TrainOptions, write_args_yaml, resume_options
#include "train/training_model.h"  // NamedValues, the loss and metric names

namespace auxft::train {

// One epoch as results.csv records it. The losses and the model's metrics are
// named as TrainingModel::loss_names() / metric_names(); an epoch without
// validation has NaN validation values and fitness -1.
struct EpochSummary {
  int64_t epoch = 0;      // 1-based
  NamedValues train_loss;  // running means over the epoch
  double precision = 0, recall = 0, map50 = 0, map50_95 = 0;  // detection metrics (B)
  NamedValues val_loss;
  NamedValues val_metrics;  // e.g. "cos_sim"
  double fitness = 0;       // 0.1 mAP50 + 0.9 mAP50-95
  // The value named `name`; throws std::out_of_range naming it when absent.
  static double value(const NamedValues& values, const std::string& name);
};

struct TrainResult {
  std::string run_dir;
  std::vector<EpochSummary> epochs;
  std::string last, best;
};

// Calls into the training loop, for tests and tools; each is optional. A hook
// that throws stops the run with its exception (validation's EMA weights are
// swapped back first).
struct TrainHooks {
  // After the loss of each training batch, before its NaN/Inf check: may
  // change the value checked (e.g. to NaN); what is back-propagated is not changed.
  std::function<void(int64_t epoch, int64_t iter, double& loss)> on_loss;
  // After each optimizer step and EMA update, with the parameters (e.g. to poison one).
  std::function<void(int64_t epoch, int64_t iter, const std::vector<Tensor>& params)> on_batch_end;
  // After each validation batch (batch: 1-based), while the validated weights are in the model.
  std::function<void(int64_t batch)> on_val_batch_end;
  // With each batch's images and the oracle targets its distillation loss used
  // (online or cached; training: false in validation).
  std::function<void(const Tensor& images, const Tensor& targets, bool training)> on_oracle_targets;
};

// Runs the whole training. Throws std::invalid_argument on a bad option
// (e.g. a non-finite or non-positive lr), std::runtime_error with a clear
// message on bad input (missing files, stale or missing oracle entries, NaN
// loss, a resume with changed options).
TrainResult train(const TrainOptions& opt, const TrainHooks& hooks = {});

}  // namespace auxft::train
