// The trainer's run, shared by its two halves: train/trainer.cpp (the epoch
// loop, validation, results) and train/run_checkpoints.cpp (model building,
// checkpoints, resume and their repair). Private to train/: include nowhere else.
#pragma once

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/ops/ops.h"
#include "util/progress.h"
#include "data/yolo_dataset.h"
#include "nn/safetensors.h"
#include "nn/translator.h"
#include "nn/yolo/postprocess.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"
#include "train/batch_source.h"
#include "train/checkpoint.h"
#include "train/ema.h"
#include "train/metrics.h"
#include "train/optimizer.h"
#include "train/plot.h"
#include "train/run_dir.h"
#include "train/schedule.h"
#include "train/trainer.h"
#include "util/atomic_file.h"

namespace auxft::train::detail {

namespace fs = std::filesystem;

// %.17g: every double written to results.csv and metadata round-trips.
std::string g17(double v);

// The model being trained: detector, translator, ColMap; state-dict names
// do not collide ("model.*", "fmap*", "colmap.*").
struct AuxftModel {
  std::shared_ptr<nn::YoloV8> yolo;
  std::shared_ptr<nn::Translator> translator;  // null without distillation
  std::shared_ptr<nn::ColMap> colmap;          // null unless --colmap

  nn::NamedTensors state_dict() const {
    nn::NamedTensors all = yolo->state_dict();
    if (translator)
      for (auto& kv : translator->state_dict()) all.push_back(kv);
    if (colmap)
      for (auto& [k, t] : colmap->state_dict()) all.emplace_back("colmap." + k, t);
    return all;
  }
  void train(bool on) {
    yolo->train(on);
    if (translator) translator->train(on);
    if (colmap) colmap->train(on);
  }
};

class Run {
 public:
  explicit Run(const TrainOptions& opt) : opt_(opt) {}
  TrainResult go();

 private:
  void build_model();
  Metadata model_metadata(int64_t epoch) const;
  fs::path weights_file(const char* name) const { return dir_ / "weights" / name; }
  void write_model_file(const fs::path& path, int64_t epoch);
  TrainingState make_state(int64_t epoch) const;
  void save_checkpoint(int64_t epoch, bool improved);
  std::string first_non_finite_state() const;
  void require_finite_state(int64_t epoch) const;
  std::string kept_checkpoint() const;
  std::string save_on_nan_stop();
  void remove_stale_temp_files() const;
  void load_model(const nn::NamedTensors& tensors, const std::string& source);
  void load_model_from_last(int64_t state_epoch);
  bool repair_last(int64_t epoch);
  bool repair_best(int64_t epoch);
  void ensure_best_exists();
  void resume();
  void train_epoch(int64_t epoch, EpochSummary& s);
  void validate(EpochSummary& s);

  TrainOptions opt_;
  fs::path dir_;
  data::DataYaml yaml_;
  AuxftModel model_;
  std::unique_ptr<Optimizer> optim_;
  WarmupCosine sched_;
  std::unique_ptr<BlendEma> blend_ema_;
  std::unique_ptr<ModelEma> model_ema_;
  std::unique_ptr<BatchSource> train_src_, val_src_;
  DetectionLossConfig loss_cfg_;
  int64_t start_epoch_ = 0, step_ = 0;
  int64_t saved_epoch_ = 0;  // the epoch of the checkpoint on disk (0: none yet)
  double best_fitness_ = -1;
  int64_t best_epoch_ = 0;   // the epoch best.safetensors holds (0: none yet, -1: unknown, an older state)
  std::array<int64_t, 2> grid_{0, 0};
};

}  // namespace auxft::train::detail
