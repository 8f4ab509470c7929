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
  train_only_ = train_only_of(opt_);
  if (train_only_ != TrainOnly::all) {
    carried_ = load_whole_detector(opt_.weights, train_only_, *model_.yolo);
    std::fprintf(stderr, "train: initialised from %s: the whole detector, class branch included\n",
                 opt_.weights.c_str());
  } else if (!opt_.weights.empty()) {
    // Every tensor but the class branch (its width depends on nc), as the reference.
    const nn::Checkpoint f = nn::Checkpoint::load(opt_.weights);
    nn::NamedTensors keep;
    for (auto& kv : f.detector_tensors())
      if (!nn::ckpt::has_prefix(kv.first, nn::ckpt::kClassBranchPrefix)) keep.push_back(kv);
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
    model_.teacher = make_online_teacher(opt_);  // null with --oracle-cache (train/teacher_policy.h)
    model_.on_targets = hooks_.on_oracle_targets;
  }
  freeze_untrained(train_only_, model_);
}

nn::CheckpointMeta Run::model_metadata(int64_t epoch) const {
  nn::CheckpointMeta m;
  m.kind = nn::CheckpointKind::trained;
  m.version = nn::current_version(m.kind);
  m.scale = model_.yolo->arch().back();
  m.nc = model_.yolo->nc();
  m.names = yaml_.names;
  m.imgsz = opt_.imgsz;
  m.translator = opt_.distill ? opt_.translator : "none";
  m.resample = nn::parse_resample_rule(opt_.resample);
  m.oracle.cache = opt_.oracle_cache;
  if (train_only_ == TrainOnly::head) {  // the carried Translator's description, as --weights had it
    m.translator = carried_.translator;
    m.resample = carried_.resample;
    m.oracle.cache = carried_.oracle_cache;
  }
  m.source = "auxft train " + opt_.data;
  m.epoch = epoch;
  return m;
}

// What last/best.safetensors hold: the model, with --ema model the EMA shadow
// in place of the detector's live tensors (as ultralytics saves its EMA; the
// shadow is also what validation measured), and the carried tensors.
nn::NamedTensors Run::model_file_tensors() const {
  nn::NamedTensors tensors = model_.state_dict();  // the detector's first, in the shadow's order
  if (ema_ && ema_->evaluates_shadow()) {
    const NamedTensors& shadow = ema_->shadow();
    for (size_t i = 0; i < shadow.size(); ++i) {
      if (tensors.at(i).first != shadow[i].first)
        throw std::logic_error("train: EMA entry '" + shadow[i].first + "' where '" + tensors[i].first + "' is");
      tensors[i].second = shadow[i].second;
    }
  }
  for (const auto& kv : carried_.tensors) tensors.push_back(kv);
  return tensors;
}

void Run::write_model_file(const fs::path& path, int64_t epoch) {
  nn::Checkpoint{model_metadata(epoch), model_file_tensors()}.save(path.string());
}

TrainingState Run::make_state(int64_t epoch) const {
  TrainingState st;
  st.model = model_.state_dict();
  st.optimizer = optim_->state();
  st.ema = ema_->shadow();
  st.meta.epoch = epoch;
  st.meta.step = step_;
  st.meta.best_fitness = best_fitness_;
  st.meta.best_epoch = best_epoch_;
  st.meta.ema_updates = ema_->updates();
  st.meta.epochs = opt_.epochs;
  return st;
}

// last_state first: it is the resume unit and holds the model, so a crash
// after it leaves a last.safetensors that resume re-writes from it; a crash
// before it leaves the previous, complete checkpoint.
void Run::save_checkpoint(int64_t epoch, bool improved) {
  make_state(epoch).save(weights_file("last_state.safetensors").string());
  saved_epoch_ = epoch;
  write_model_file(weights_file("last.safetensors"), epoch);
  if (improved) write_model_file(weights_file("best.safetensors"), epoch);
}

std::string Run::first_non_finite_state() const {
  std::string bad = first_non_finite(model_.state_dict());
  if (bad.empty()) bad = first_non_finite(optim_->state());
  if (bad.empty()) bad = first_non_finite(ema_->shadow());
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
  if (!world_.is_main()) return "rank 0 saves what it can";
  const std::string bad = first_non_finite(model_file_tensors());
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
  using namespace nn::ckpt;
  nn::NamedTensors yolo_t, tr_t, cm_t;  // by prefix; anything else goes to the Translator, which refuses it
  for (auto& [k, t] : tensors) {
    if (has_prefix(k, kDetectorPrefix)) yolo_t.emplace_back(k, t);
    else if (has_prefix(k, kColMapPrefix)) cm_t.emplace_back(strip_prefix(k, kColMapPrefix), t);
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
  const nn::Checkpoint mf = nn::Checkpoint::load(last.string());
  const int64_t e_model = mf.meta.epoch;
  if (e_model < 0) throw std::runtime_error(last.string() + ": metadata has no " + nn::ckpt::kEpoch);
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
    const int64_t epoch = nn::Checkpoint::load(path.string()).meta.epoch;
    return epoch >= 0 ? epoch : -2;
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

void Run::save_period_copy(int64_t epoch) {
  if (opt_.save_period <= 0 || epoch % opt_.save_period != 0) return;
  write_model_file(dir_ / "weights" / ("epoch" + std::to_string(epoch) + ".safetensors"), epoch);
}

// As ultralytics' EarlyStopping, on validated epochs: `patience` epochs after
// the best one (the epoch best.safetensors holds) without a better fitness.
// Rank 0 decides and tells the others, which wait for it in the broadcast.
bool Run::stop_early(bool validated, int64_t epoch) {
  if (opt_.patience <= 0 || epoch >= opt_.epochs) return false;
  int64_t stop = world_.is_main() && validated && best_epoch_ > 0 && epoch - best_epoch_ >= opt_.patience;
  if (distributed()) world_.broadcast(&stop, sizeof stop);
  if (stop && world_.is_main())
    std::fprintf(stderr,
                 "train: stopping early after epoch %lld: no better fitness in the last %lld epochs (best: epoch "
                 "%lld, fitness %.4g, in best.safetensors; --patience %lld, 0 = never stop)\n",
                 static_cast<long long>(epoch), static_cast<long long>(epoch - best_epoch_),
                 static_cast<long long>(best_epoch_), best_fitness_, static_cast<long long>(opt_.patience));
  return stop != 0;
}

// A run directory is kept once it holds a file in weights/ (a checkpoint, or
// the weights a NaN stop saved); one that exists from before is never removed.
void Run::remove_unused_run_dir() noexcept {
  if (!made_dir_ || !world_.is_main()) return;
  std::error_code ec;
  for (const fs::directory_entry& e : fs::directory_iterator(dir_ / "weights", ec))
    if (e.is_regular_file(ec)) return;
  if (fs::remove_all(dir_, ec) > 0 && !ec)
    std::fprintf(stderr, "train: removed %s (made by this run, which stopped before its first checkpoint)\n",
                 dir_.string().c_str());
}

void Run::resume() {
  const fs::path state = weights_file("last_state.safetensors");
  if (!fs::exists(state))
    throw std::runtime_error("train --resume: " + state.string() +
                             " missing (finish at least one epoch before resuming; a run stopped in its first "
                             "epoch starts again without --resume)");
  const TrainingState st = TrainingState::load(state.string());
  const int64_t epoch = st.meta.epoch;
  if (!st.model.empty()) load_model(st.model, state.string());
  else load_model_from_last(epoch);
  // Optimizer slots come back in the parameters' dtype.
  std::vector<std::pair<std::string, Tensor>> slots;
  for (auto& [k, t] : st.optimizer) slots.emplace_back(k, k == "steps" ? t : t.to(DType::f32));
  optim_->load_state(slots);
  ema_->restore_shadow(st.ema, state.string());
  if (ema_->keeps_update_count()) {
    if (st.meta.ema_updates < 0)
      throw std::runtime_error(state.string() + ": metadata has no " + nn::ckpt::kEmaUpdates + " (needed by --ema model)");
    ema_->set_updates(st.meta.ema_updates);
  }
  start_epoch_ = saved_epoch_ = epoch;
  step_ = st.meta.step;
  best_fitness_ = st.meta.best_fitness;
  best_epoch_ = st.meta.best_epoch;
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
