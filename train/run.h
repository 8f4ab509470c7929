// The trainer's run, shared by its two halves: train/trainer.cpp (the epoch
// loop, validation, results) and train/run_checkpoints.cpp (model building,
// checkpoints, resume and their repair). Private to train/: include nowhere else.
#pragma once

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/autograd/tape.h"
#include "dist/process_group.h"
#include "core/ops/ops.h"
#include "util/progress.h"
#include "util/run_lock.h"
#include "data/yolo_dataset.h"
#include "nn/safetensors.h"
#include "nn/translator.h"
#include "nn/yolo/postprocess.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"
#include "train/batch_source.h"
#include "train/checkpoint.h"
#include "train/ddp_reducer.h"
#include "train/ema.h"
#include "train/metrics.h"
#include "train/optimizer.h"
#include "train/plot.h"
#include "train/results_csv.h"
#include "train/schedule.h"
#include "train/teacher_policy.h"
#include "train/trainable_subset.h"
#include "train/trainer.h"
#include "train/training_model.h"
#include "util/atomic_file.h"
#include "util/run_dir.h"

namespace auxft::train::detail {

namespace fs = std::filesystem;

// %.17g: every double written to results.csv and metadata round-trips.
std::string g17(double v);

// The BN running statistics from before the current step, copied into one
// set of tensors kept between steps. Only a NaN stop before the run's first
// checkpoint needs them (it saves the weights from before the failing step);
// once an epoch is saved, that checkpoint is the last good state and no copy
// is taken.
class BufferSnapshot {
 public:
  void take(const nn::NamedTensors& buffers);
  void restore();  // into the tensors of the last take()

 private:
  nn::NamedTensors live_;
  std::vector<Tensor> saved_;
};

// --bn-eval: every BatchNorm of the model in eval mode (train/ddp_run.cpp).
void freeze_batch_norm(TrainingModel& m);

class Run {
 public:
  Run(const TrainOptions& opt, TrainHooks hooks) : opt_(opt), hooks_(std::move(hooks)) {}
  TrainResult go();

 private:
  void build_model();
  nn::CheckpointMeta model_metadata(int64_t epoch) const;
  fs::path weights_file(const char* name) const { return dir_ / "weights" / name; }
  nn::NamedTensors model_file_tensors() const;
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
  // Issue 14: --save-period's weights/epochN copy, --patience's early stop
  // (agreed by every rank), and the removal of a run directory that this run
  // made and left with no checkpoint (a failure before the first epoch).
  void save_period_copy(int64_t epoch);
  bool stop_early(bool validated, int64_t epoch);
 public:
  void remove_unused_run_dir() noexcept;
 private:
  void train_epoch(int64_t epoch, EpochSummary& s);
  // b: this rank's share of the global batch; null only for a data-parallel
  // rank whose share is empty (it still takes part in the all-reduce).
  NamedValues step(const TrainBatch* b, int64_t epoch, int64_t it);
  NamedValues forward_backward(const TrainBatch& b, int64_t epoch, int64_t it);
  // Data-parallel (train/ddp_run.cpp).
  NamedValues ddp_forward_backward(const TrainBatch* b, int64_t epoch, int64_t it);
  void resolve_run_dir();
  void check_same_config();
  void broadcast_state();
  bool distributed() const { return world_.size() > 1; }
  [[noreturn]] void stop_on_non_finite_loss(double loss, const NamedValues& items, int64_t epoch, int64_t it);
  void roll_back_failed_step();
  void validate(EpochSummary& s);

  TrainOptions opt_;
  TrainHooks hooks_;
  const dist::ProcessGroup& world_ = dist::world();
  std::unique_ptr<GradientReducer> reducer_;  // data-parallel only
  double backward_s_ = 0;                     // data-parallel: time in backward, for the summary
  fs::path dir_;
  bool made_dir_ = false;  // dir_ did not exist before this run
  std::optional<util::RunLock> lock_;  // dir_/.auxft.lock, held by rank 0 while the run writes (issue 15)
  data::DataYaml yaml_;
  TrainingModel model_;
  TrainOnly train_only_ = TrainOnly::all;
  CarriedParts carried_;        // head: the Translator/ColMap of --weights, written unchanged
  std::unique_ptr<Optimizer> optim_;
  std::vector<Tensor> params_;  // the optimizer's, in group order
  WarmupCosine sched_;
  std::unique_ptr<Ema> ema_;    // make_ema(--ema) over the detector's state
  BufferSnapshot bn_before_step_;
  std::unique_ptr<BatchSource> train_src_, val_src_;
  int64_t start_epoch_ = 0, step_ = 0;
  int64_t saved_epoch_ = 0;  // the epoch of the checkpoint on disk (0: none yet)
  double best_fitness_ = -1;
  int64_t best_epoch_ = 0;   // the epoch best.safetensors holds (0: none yet, -1: unknown, an older state)
};

}  // namespace auxft::train::detail
