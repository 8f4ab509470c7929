// Model building, checkpoints, resume and their repair: the Run methods
// declared in train/run.h that touch files under weights/.
#include "train/run.h"

namespace auxft::train::detail {

std::string g17(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

void Run::build_model() {
  nn::YoloV8Options yo;
  yo.scale = opt_.model_scale[0];  // one of n, s, m, l, x (check_options)
  yo.nc = static_cast<int64_t>(yaml_.names.size());
  yo.seed = opt_.seed;
  model_.yolo = std::make_shared<nn::YoloV8>(yo);
  if (!opt_.weights.empty()) {
    // Every tensor but the class branch (its width depends on nc), as the reference.
    nn::SafetensorsFile f = nn::read_safetensors(opt_.weights);
    nn::NamedTensors keep;
    for (auto& kv : f.tensors)
      if (kv.first.find("model.22.cv3") == std::string::npos && kv.first.rfind("model.", 0) == 0) keep.push_back(kv);
    nn::LoadReport rep = model_.yolo->load_state_dict(keep, nn::LoadMode::partial, opt_.weights, false);
    std::fprintf(stderr, "train: initialised from %s: %s\n", opt_.weights.c_str(), rep.summary().c_str());
  }
  Generator gen(opt_.seed + 1);
  if (opt_.distill) {
    nn::TranslatorConfig tc;
    tc.variant = nn::parse_translator_variant(opt_.translator);
    tc.resample = nn::parse_resample_rule(opt_.resample);
    const auto ch = model_.yolo->feature_channels();
    tc.in_channels = {ch[0], ch[1], ch[2]};
    model_.translator = std::make_shared<nn::Translator>(tc, &gen);
    if (opt_.colmap) model_.colmap = std::make_shared<nn::ColMap>(tc.oracle_dim, &gen);
  }
  loss_cfg_.nc = yo.nc;
}

Metadata Run::model_metadata(int64_t epoch) const {
  // auxft.model / auxft.nc / auxft.names as every weights file (nn/yolo/yolov8_io.h).
  Metadata m = nn::yolov8_metadata(*model_.yolo, yaml_.names, "auxft train " + opt_.data);
  m["format"] = "auxft-checkpoint-1";
  std::string names;  // also newline-separated, for readers of the plain "names" key
  for (size_t i = 0; i < yaml_.names.size(); ++i) names += (i ? "\n" : "") + yaml_.names[i];
  m["names"] = names;
  m["imgsz"] = std::to_string(opt_.imgsz);
  m["strides"] = "8,16,32";
  m["translator"] = opt_.distill ? opt_.translator : "none";
  m["resample"] = opt_.resample;
  m["oracle_cache"] = opt_.oracle_cache;
  m["epoch"] = std::to_string(epoch);
  return m;
}

void Run::write_model_file(const fs::path& path, int64_t epoch) {
  save_model_checkpoint(path.string(), model_.state_dict(), model_metadata(epoch));
}

TrainingState Run::make_state(int64_t epoch) const {
  TrainingState st;
  st.model = model_.state_dict();
  st.optimizer = optim_->state();
  if (blend_ema_) st.ema = blend_ema_->shadow();
  if (model_ema_) st.ema = model_ema_->shadow();
  st.meta["format"] = "auxft-train-state-2";
  st.meta["epoch"] = std::to_string(epoch);
  st.meta["step"] = std::to_string(step_);
  st.meta["best_fitness"] = g17(best_fitness_);
  st.meta["best_epoch"] = std::to_string(best_epoch_);
  st.meta["ema_updates"] = std::to_string(model_ema_ ? model_ema_->updates() : 0);
  st.meta["epochs"] = std::to_string(opt_.epochs);
  return st;
}

// last_state first: it is the resume unit and holds the model, so a crash
// after it leaves a last.safetensors that resume re-writes from it; a crash
// before it leaves the previous, complete checkpoint.
void Run::save_checkpoint(int64_t epoch, bool improved) {
  save_training_state(weights_file("last_state.safetensors").string(), make_state(epoch));
  saved_epoch_ = epoch;
  write_model_file(weights_file("last.safetensors"), epoch);
  if (improved) write_model_file(weights_file("best.safetensors"), epoch);
}

std::string Run::first_non_finite_state() const {
  std::string bad = first_non_finite(model_.state_dict());
  if (bad.empty()) bad = first_non_finite(optim_->state());
  if (bad.empty() && blend_ema_) bad = first_non_finite(blend_ema_->shadow());
  if (bad.empty() && model_ema_) bad = first_non_finite(model_ema_->shadow());
  return bad;
}

void Run::require_finite_state(int64_t epoch) const {
  const std::string bad = first_non_finite_state();
  if (!bad.empty())
    throw std::runtime_error("train: '" + bad + "' holds NaN or Inf after epoch " + std::to_string(epoch + 1) +
                             "; stopped, " + kept_checkpoint());
}

std::string Run::kept_checkpoint() const {
  if (saved_epoch_ == 0) return "nothing saved (no epoch completed)";
  return "kept " + weights_file("last.safetensors").string() + " from epoch " + std::to_string(saved_epoch_) +
         " (the last good weights; --resume continues from there)";
}

// A NaN stop never touches the checkpoint of a completed epoch. In the first
// epoch there is none: the weights from before the failing step (if finite)
// go to last.safetensors for inspection, with no state (nothing to resume).
std::string Run::save_on_nan_stop() {
  if (saved_epoch_ > 0) return kept_checkpoint();
  const std::string bad = first_non_finite(model_.state_dict());
  if (!bad.empty()) return "nothing saved ('" + bad + "' holds NaN or Inf, no epoch completed)";
  const fs::path last = weights_file("last.safetensors");
  write_model_file(last, 0);
  return "the weights from before this step saved to " + last.string() +
         " (epoch 0; no epoch completed, nothing to resume)";
}

void Run::remove_stale_temp_files() const {
  const int n = util::remove_stale_temp_files(dir_) + util::remove_stale_temp_files(dir_ / "weights");
  if (n > 0)
    std::fprintf(stderr, "train: removed %d temporary file(s) left by an interrupted run in %s\n", n,
                 dir_.string().c_str());
}

void Run::load_model(const nn::NamedTensors& tensors, const std::string& source) {
  nn::NamedTensors yolo_t, tr_t, cm_t;  // by prefix
  for (auto& [k, t] : tensors) {
    if (k.rfind("model.", 0) == 0) yolo_t.emplace_back(k, t);
    else if (k.rfind("colmap.", 0) == 0) cm_t.emplace_back(k.substr(7), t);
    else tr_t.emplace_back(k, t);
  }
  model_.yolo->load_state_dict(yolo_t, nn::LoadMode::strict, source);
  if (model_.translator) model_.translator->load_state_dict(tr_t, nn::LoadMode::strict, source);
  if (model_.colmap) model_.colmap->load_state_dict(cm_t, nn::LoadMode::strict, source);
}

// States of older runs hold no model: it comes from last.safetensors, which must be of the same epoch.
void Run::load_model_from_last(int64_t state_epoch) {
  const fs::path last = weights_file("last.safetensors"), state = weights_file("last_state.safetensors");
  if (!fs::exists(last))
    throw std::runtime_error("train --resume: " + last.string() + " missing (" + state.string() +
                             " of an older run holds no model)");
  nn::SafetensorsFile mf = nn::read_safetensors(last.string());
  const int64_t e_model = meta_int(mf.metadata, "epoch", last.string());
  if (e_model != state_epoch)
    throw std::runtime_error("train --resume: " + last.string() + " is from epoch " + std::to_string(e_model) +
                             " but " + state.string() + " from epoch " + std::to_string(state_epoch) +
                             " (interrupted while saving?)");
  load_model(mf.tensors, last.string());
}

// The "epoch" of a model file; -1 when missing, -2 when unreadable.
int64_t model_file_epoch(const fs::path& path) {
  if (!fs::exists(path)) return -1;
  try {
    return meta_int(nn::read_safetensors(path.string()).metadata, "epoch", path.string());
  } catch (const std::exception&) {
    return -2;
  }
}

std::string file_condition(int64_t file_epoch) {
  return file_epoch == -1 ? "missing" : file_epoch == -2 ? "unreadable" : "from epoch " + std::to_string(file_epoch);
}

// After a crash between the two writes: last.safetensors is derived from the state.
bool Run::repair_last(int64_t epoch) {
  const fs::path last = weights_file("last.safetensors");
  const int64_t file_epoch = model_file_epoch(last);
  if (file_epoch == epoch) return false;
  write_model_file(last, epoch);
  std::fprintf(stderr, "train: %s was %s; re-written from last_state.safetensors (epoch %lld)\n",
               last.string().c_str(), file_condition(file_epoch).c_str(), static_cast<long long>(epoch));
  return true;
}

// best.safetensors must hold the state's best epoch: re-written from the state
// when that is the state's own epoch (a crash before its rename), else the
// next validated epoch writes it.
bool Run::repair_best(int64_t epoch) {
  const fs::path best = weights_file("best.safetensors");
  const int64_t file_epoch = model_file_epoch(best);
  if (best_epoch_ == 0 || file_epoch == best_epoch_ || (best_epoch_ == -1 && file_epoch >= 0)) return false;
  if (best_epoch_ == epoch) {
    write_model_file(best, epoch);
    std::fprintf(stderr, "train: %s was %s; re-written from last_state.safetensors (epoch %lld, the best)\n",
                 best.string().c_str(), file_condition(file_epoch).c_str(), static_cast<long long>(epoch));
    return true;
  }
  const std::string which =
      best_epoch_ > 0 ? "the best was epoch " + std::to_string(best_epoch_) : "an older state: no best epoch recorded";
  std::fprintf(stderr, "train: %s is %s (%s); the next validated epoch writes it\n", best.string().c_str(),
               file_condition(file_epoch).c_str(), which.c_str());
  best_fitness_ = -1;
  best_epoch_ = 0;
  return true;
}

// As ultralytics, a finished run always has a best file.
void Run::ensure_best_exists() {
  const fs::path best = weights_file("best.safetensors");
  if (fs::exists(best)) return;
  write_model_file(best, opt_.epochs);
  std::fprintf(stderr, "train: no best.safetensors; wrote the final model (epoch %lld) as %s\n",
               static_cast<long long>(opt_.epochs), best.string().c_str());
}

void Run::resume() {
  const fs::path state = weights_file("last_state.safetensors");
  if (!fs::exists(state))
    throw std::runtime_error("train --resume: " + state.string() +
                             " missing (finish at least one epoch before resuming; a run stopped in its first "
                             "epoch starts again without --resume)");
  TrainingState st = load_training_state(state.string());
  const int64_t epoch = meta_int(st.meta, "epoch", state.string());
  if (!st.model.empty()) load_model(st.model, state.string());
  else load_model_from_last(epoch);
  // Optimizer slots come back in the parameters' dtype.
  std::vector<std::pair<std::string, Tensor>> slots;
  for (auto& [k, t] : st.optimizer) slots.emplace_back(k, k == "steps" ? t : t.to(DType::f32));
  optim_->load_state(slots);
  auto restore_shadow = [&](NamedTensors& shadow) {
    if (shadow.size() != st.ema.size()) throw std::runtime_error(state.string() + ": EMA entries do not match the model");
    for (size_t i = 0; i < shadow.size(); ++i) {
      if (shadow[i].first != st.ema[i].first)
        throw std::runtime_error(state.string() + ": EMA entry '" + st.ema[i].first + "' where '" + shadow[i].first + "' was expected");
      shadow[i].second.copy_(st.ema[i].second);
    }
  };
  if (blend_ema_) restore_shadow(blend_ema_->shadow());
  if (model_ema_) {
    restore_shadow(model_ema_->shadow());
    model_ema_->set_updates(meta_int(st.meta, "ema_updates", state.string()));
  }
  start_epoch_ = saved_epoch_ = epoch;
  step_ = meta_int(st.meta, "step", state.string());
  best_fitness_ = meta_double(st.meta, "best_fitness", state.string());
  best_epoch_ = st.meta.count("best_epoch") ? meta_int(st.meta, "best_epoch", state.string()) : -1;
  bool repaired = !st.model.empty() && repair_last(epoch);
  repaired = repair_best(epoch) || repaired;
  if (epoch >= opt_.epochs) {
    // A run killed while saving its last epoch is finished once its files are repaired.
    if (!repaired)
      throw std::runtime_error(weights_file("last.safetensors").string() + " training to " +
                               std::to_string(opt_.epochs) + " epochs is finished, nothing to resume");
    std::fprintf(stderr, "train: %s: training to %lld epochs is finished; its files are complete again\n",
                 dir_.string().c_str(), static_cast<long long>(opt_.epochs));
    return;
  }
  std::fprintf(stderr, "train: resuming %s from epoch %lld (step %lld)\n", dir_.string().c_str(),
               static_cast<long long>(start_epoch_ + 1), static_cast<long long>(step_));
}

}  // namespace auxft::train::detail
