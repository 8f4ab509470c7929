// The AuXFT trainer: YOLOv8 detection training with the Translator distilled
// towards cached oracle features (spec auxft.md §2), in the ultralytics run
// layout (args.yaml, results.csv, results.png, weights/{last,best}.safetensors).
//
// Per iteration: L = (7.5 L_box + 0.5 L_cls + 1.5 L_dfl)          (detection, as the reference: yo / B)
//                  + sum_{i=1..3} [MSE + L1](R_i, O)              (distillation, unless --no-distill)
//                  + [MSE + L1](ColMap(O), O)                      (optional ColMap)
// then backward, gradient clipping (max norm 10), Adam(0.937, 0.999) with
// warmup + cosine lr and weight decay scaled with lr, and the reference's
// 0.6/0.4 blend EMA every 10 steps (or ultralytics' ModelEMA, or none).
// Resume continues bit for bit from the last completed epoch with the run's
// own options (args.yaml); a NaN or Inf loss (or non-finite weights) stops
// training and keeps the last good checkpoint: nothing non-finite is ever
// written (docs/train.md, "Checkpoints and resume").
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "train/detection_loss.h"
#include "train/train_options.h"  // TrainOptions, write_args_yaml, resume_options

namespace auxft::train {

struct EpochSummary {
  int64_t epoch = 0;  // 1-based
  double box = 0, cls = 0, dfl = 0, distill = 0;
  double precision = 0, recall = 0, map50 = 0, map50_95 = 0;
  double val_box = 0, val_cls = 0, val_dfl = 0, val_distill = 0, val_cos = 0;
  double fitness = 0;
};

struct TrainResult {
  std::string run_dir;
  std::vector<EpochSummary> epochs;
  std::string last, best;
};

// Runs the whole training. Throws std::invalid_argument on a bad option
// (e.g. a non-finite or non-positive lr), std::runtime_error with a clear
// message on bad input (missing files, stale or missing oracle entries, NaN
// loss, a resume with changed options).
TrainResult train(const TrainOptions& opt);

}  // namespace auxft::train
