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
#include <functional>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "core/tensor.h"
#include "train/detection_loss.h"

namespace auxft::train {

struct TrainOptions {
  std::string data;              // data.yaml
  std::string oracle_cache;      // directory of the cached oracle features ("" only with --no-distill)
  std::string weights;           // optional initial yolov8 weights (class branch not copied)
  std::string model_scale = "n";
  std::string translator = "3x3";
  std::string resample = "reference";
  bool distill = true;
  bool colmap = false;
  int64_t imgsz = 672;
  int64_t epochs = 50;
  int64_t batch = 16;
  int64_t workers = 2;
  std::string optimizer = "adam";  // adam | adamw | sgd
  double lr = 1e-3;
  double weight_decay = 1e-4;
  bool decay_norm_and_bias = false;  // the reference decays BN and biases too (its 'Norm' filter matches nothing)
  int64_t warmup_iters = 1000;
  std::string ema = "blend";       // blend | model | none
  double grad_clip = 10.0;
  double val_iou = 0.7;
  uint64_t seed = 42;
  std::string out = "runs/train/exp";
  bool exist_ok = false;
  bool resume = false;
  int64_t max_batches = 0;         // > 0: cap the batches per epoch (smoke runs)
  int64_t val_period = 1;          // validate every k epochs (and always after the last)
  bool augment = true;             // flip + HSV (oracle-consistent)
  // The options set explicitly, by their CLI names without "--" ("imgsz",
  // "oracle-cache", "no-distill", ...). With --resume, an explicit option that
  // differs from the run's args.yaml is an error; the others come from
  // args.yaml. Unset (API callers): every option counts as explicit.
  std::optional<std::set<std::string>> explicit_options;
  // Test hooks: a value added to the loss at (epoch, iteration), e.g. NaN;
  // a call after each optimizer step with the parameters (e.g. to poison one).
  std::function<double(int64_t epoch, int64_t iter)> loss_injection;
  std::function<void(int64_t epoch, int64_t iter, const std::vector<Tensor>& params)> after_step;
};

// The options that --resume may change (the others are fixed at the start;
// epochs too, as ultralytics: the lr schedule depends on it).
inline const std::set<std::string> kResumeMayChange = {"workers"};

// args.yaml: the run's resolved options (ultralytics keys: lr0, model yolov8n, save_dir, ...).
void write_args_yaml(const std::string& path, const TrainOptions& o);
// The options to resume the run in given.out with: its args.yaml, with
// given's out, resume, hooks and the options of kResumeMayChange that were
// given. Throws std::runtime_error naming every explicit option that differs
// (the option, the run's value and the new one), or when args.yaml is missing.
TrainOptions resume_options(const TrainOptions& given);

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
