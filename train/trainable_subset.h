// --train-only (train/train_options.def): which part of the model a run trains.
//   all         everything (pre-training, spec auxft.md §2)
//   head        only the class branch "model.22.cv3" (the reference's
//               finetune_core_icub.py, spec §2.9): the whole model stays in
//               eval mode (BN running statistics never move), the EMA blends
//               every key, cv3 included; detection loss only. The Translator
//               and ColMap of --weights are carried unchanged into the output.
//   translator  the detector of --weights frozen in eval mode and only the
//               Translator (+ColMap) trained by distillation (issue 11 item
//               5's diagnostic: "better metric" vs "better backbone").
// Both load the WHOLE detector of --weights, class branch included.
// Frozen means requires_grad off: no op records a node for the detector, so
// its features reach the Translator as constants and the backward pass
// stops there.
#pragma once

#include <set>
#include <string>

#include "nn/module.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "train/ema.h"
#include "train/train_options.h"
#include "train/training_model.h"

namespace auxft::train {

enum class TrainOnly { all, head, translator };

// opt.train_only as the enum (check_options has checked the spelling).
TrainOnly train_only_of(const TrainOptions& opt);

// Throws std::invalid_argument naming the options: head with distillation,
// translator without, either without --weights.
void check_train_only(const TrainOptions& opt);

// What --weights gives a head or translator run besides the detector: the
// tensors that run does not build (head: the Translator "fmap*" and ColMap
// "colmap.*") with the metadata describing them, written unchanged into
// every model file of the run.
struct CarriedParts {
  nn::NamedTensors tensors;
  std::string translator = "none";
  nn::ResampleRule resample = nn::ResampleRule::reference;
  std::string oracle_cache;
};

// Loads the whole detector of `weights` into yolo (strict: every tensor,
// the class branch too; the data's class count must be the checkpoint's) and
// returns what a head run carries. Throws std::runtime_error naming the file.
CarriedParts load_whole_detector(const std::string& weights, TrainOnly mode, nn::YoloV8& yolo);

// Freezes what the mode does not train; head: every detector parameter but
// model.22.cv3.*; translator: the whole detector. Throws std::logic_error
// when a head run would train a parameter outside the class branch.
void freeze_untrained(TrainOnly mode, TrainingModel& m);

// The modules' train/eval modes during a training epoch (all: train; head:
// eval; translator: detector eval, Translator and ColMap train).
void set_training_mode(TrainOnly mode, TrainingModel& m);

// What the EMA covers: head blends every key (no free class branch) and
// leaves the frozen tensors alone; translator leaves the whole detector alone.
EmaScope ema_scope(TrainOnly mode, const TrainingModel& m);

// One line for the start of the run ("" for all).
std::string describe(TrainOnly mode, const TrainingModel& m);

}  // namespace auxft::train
