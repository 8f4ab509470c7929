#include "train/trainable_subset.h"

#include <stdexcept>

#include "nn/checkpoint.h"
#include "nn/checkpoint_keys.h"

namespace auxft::train {
namespace {

bool in_class_branch(const std::string& name) { return name.find(nn::ckpt::kClassBranchPrefix) != std::string::npos; }

int64_t count(const nn::NamedTensors& params) {
  int64_t n = 0;
  for (const auto& kv : params) n += kv.second.numel();
  return n;
}

}  // namespace

TrainOnly train_only_of(const TrainOptions& opt) {
  if (opt.train_only == "all") return TrainOnly::all;
  if (opt.train_only == "head") return TrainOnly::head;
  if (opt.train_only == "translator") return TrainOnly::translator;
  throw std::logic_error("train: train only '" + opt.train_only + "' passed check_options");
}

void check_train_only(const TrainOptions& opt) {
  const TrainOnly mode = train_only_of(opt);
  if (mode == TrainOnly::all) return;
  if (opt.weights.empty())
    throw std::invalid_argument("train: --train-only " + opt.train_only +
                                " needs --weights (the detector it starts from, class branch included)");
  if (mode == TrainOnly::head && opt.distill)
    throw std::invalid_argument(
        "train: --train-only head trains the class branch on the detection loss only; pass --no-distill (or use "
        "`auxft finetune-head`)");
  if (mode == TrainOnly::translator && !opt.distill)
    throw std::invalid_argument("train: --train-only translator trains the Translator by distillation; it cannot "
                                "be combined with --no-distill");
}

CarriedParts load_whole_detector(const std::string& weights, TrainOnly mode, nn::YoloV8& yolo) {
  const nn::Checkpoint f = nn::Checkpoint::load(weights);
  if (f.meta.nc != yolo.nc())
    throw std::runtime_error(weights + ": the detector has " + std::to_string(f.meta.nc) + " classes but the data " +
                             std::to_string(yolo.nc()) + " (--train-only loads the whole detector, class branch "
                             "included)");
  yolo.load_state_dict(f.detector_tensors(), nn::LoadMode::strict, weights);
  CarriedParts carried;
  if (mode != TrainOnly::head) return carried;
  for (const auto& kv : f.tensors)
    if (!nn::ckpt::has_prefix(kv.first, nn::ckpt::kDetectorPrefix)) carried.tensors.push_back(kv);
  carried.translator = f.meta.translator.empty() ? "none" : f.meta.translator;
  carried.resample = f.meta.resample;
  carried.oracle_cache = f.meta.oracle.cache;
  return carried;
}

void freeze_untrained(TrainOnly mode, TrainingModel& m) {
  if (mode == TrainOnly::all) return;
  m.yolo->freeze(true);
  if (mode == TrainOnly::translator) return;
  for (const auto& [name, module] : m.yolo->named_modules())
    if (name == nn::ckpt::kClassBranchPrefix) module->freeze(false);
  const nn::NamedTensors trained = m.yolo->named_parameters(true);
  if (trained.empty()) throw std::logic_error("train: the detector has no module named model.22.cv3");
  for (const auto& kv : trained)
    if (!in_class_branch(kv.first)) throw std::logic_error("train: --train-only head would train " + kv.first);
}

void set_training_mode(TrainOnly mode, TrainingModel& m) {
  m.train(mode != TrainOnly::head);
  if (mode == TrainOnly::translator) m.yolo->train(false);
}

EmaScope ema_scope(TrainOnly mode, const TrainingModel& m) {
  EmaScope scope;
  if (mode == TrainOnly::all) return scope;
  scope.blend_all = true;
  std::set<std::string> trained;
  for (const auto& kv : m.yolo->named_parameters(true)) trained.insert(kv.first);
  for (const auto& kv : m.yolo->state_dict())
    if (!trained.count(kv.first)) scope.fixed.insert(kv.first);
  return scope;
}

std::string describe(TrainOnly mode, const TrainingModel& m) {
  if (mode == TrainOnly::all) return "";
  const int64_t total = m.yolo->num_parameters();
  if (mode == TrainOnly::head)
    return "train: --train-only head: " + std::to_string(count(m.yolo->named_parameters(true))) + " of " +
           std::to_string(total) +
           " detector parameters train (model.22.cv3); the model stays in eval mode (BN statistics frozen); the "
           "EMA blends every key; the Translator of --weights is carried unchanged";
  int64_t learned = 0;
  if (m.translator) learned += count(m.translator->named_parameters(true));
  if (m.colmap) learned += count(m.colmap->named_parameters(true));
  return "train: --train-only translator: the detector (" + std::to_string(total) +
         " parameters) is frozen in eval mode; " + std::to_string(learned) +
         " Translator/ColMap parameters train by distillation";
}

}  // namespace auxft::train
