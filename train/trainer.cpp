#include "train/trainer.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/ops/ops.h"
#include "data/progress.h"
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
#include "util/atomic_file.h"

namespace auxft::train {

namespace fs = std::filesystem;

namespace {

const std::vector<std::string> kColumns = {
    "epoch", "time", "train/box_loss", "train/cls_loss", "train/dfl_loss", "train/distill_loss",
    "metrics/precision(B)", "metrics/recall(B)", "metrics/mAP50(B)", "metrics/mAP50-95(B)", "val/box_loss",
    "val/cls_loss", "val/dfl_loss", "val/distill_loss", "val/cos_sim", "lr/pg0", "lr/pg1", "lr/pg2"};

std::string g17(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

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

// ultralytics-style groups: pg0 weights (decayed), pg1 BN weights, pg2 biases
// (no decay unless decay_norm_and_bias), pg3 ColMap (2x lr, no decay, as the reference).
std::vector<ParamGroup> make_groups(const AuxftModel& m, const TrainOptions& opt) {
  ParamGroup pg0{"pg0", {}, opt.lr, opt.weight_decay, opt.lr, opt.weight_decay};
  const double nd = opt.decay_norm_and_bias ? opt.weight_decay : 0.0;
  ParamGroup pg1{"pg1", {}, opt.lr, nd, opt.lr, nd};
  ParamGroup pg2{"pg2", {}, opt.lr, nd, opt.lr, nd};
  auto add = [&](const nn::NamedTensors& params) {
    for (const auto& [name, t] : params) {
      const bool is_bias = name.size() >= 5 && name.compare(name.size() - 5, 5, ".bias") == 0;
      const bool is_bn = name.find(".bn.") != std::string::npos;
      (is_bias ? pg2 : is_bn ? pg1 : pg0).params.push_back(t);
    }
  };
  add(m.yolo->named_parameters(true));
  if (m.translator) add(m.translator->named_parameters(true));
  std::vector<ParamGroup> groups{pg0, pg1, pg2};
  if (m.colmap) {
    ParamGroup pg3{"pg3", {}, 2 * opt.lr, 0.0, 2 * opt.lr, 0.0};
    for (const auto& [name, t] : m.colmap->named_parameters(true)) pg3.params.push_back(t);
    groups.push_back(pg3);
  }
  return groups;
}

std::unique_ptr<Optimizer> make_optimizer(const std::string& kind, std::vector<ParamGroup> groups) {
  if (kind == "adam") return std::make_unique<Adam>(std::move(groups), AdamOptions{0.937, 0.999, 1e-8, false});
  if (kind == "adamw") return std::make_unique<Adam>(std::move(groups), AdamOptions{0.937, 0.999, 1e-8, true});
  if (kind == "sgd") return std::make_unique<Sgd>(std::move(groups), SgdOptions{0.937, true});
  throw std::logic_error("train: optimizer '" + kind + "' passed check_options");
}

std::vector<Tensor> all_params(const Optimizer& o) {
  std::vector<Tensor> ps;
  for (const ParamGroup& g : o.groups())
    for (const Tensor& p : g.params) ps.push_back(p);
  return ps;
}

// Mean over B, h, w of the cosine similarity of the C-vectors of a and b.
double mean_cosine(const Tensor& a, const Tensor& b) {
  Tensor num = sum(mul(a, b), {1});
  Tensor den = mul(sqrt(sum(mul(a, a), {1})), sqrt(sum(mul(b, b), {1})));
  return mean(div(num, add_scalar(den, 1e-8))).item();
}

struct RunningMean {
  double sum = 0;
  int64_t n = 0;
  void add(double v) { sum += v; ++n; }
  double value() const { return n ? sum / static_cast<double>(n) : 0.0; }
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

void Run::train_epoch(int64_t epoch, EpochSummary& s) {
  model_.train(true);
  train_src_->start_epoch(epoch);
  RunningMean box, cls, dfl, dist;
  const int64_t nb = train_src_->batches_per_epoch();
  char label[64];
  std::snprintf(label, sizeof label, "%lld/%lld", static_cast<long long>(epoch + 1), static_cast<long long>(opt_.epochs));
  Progress bar(label, nb);
  TrainBatch b;
  const std::vector<Tensor> params = all_params(*optim_);
  for (int64_t it = 0; it < nb && train_src_->next(b); ++it) {
    optim_->zero_grad();
    // A training forward updates the BN running statistics in place; keep a
    // copy so that a NaN stop can save the state from before this batch.
    nn::NamedTensors buffers = model_.yolo->named_buffers();
    std::vector<Tensor> buffers_before;
    for (const auto& kv : buffers) buffers_before.push_back(kv.second.clone());
    nn::YoloV8Output out = model_.yolo->forward(b.images);
    DetectionLossResult det = detection_loss(out.maps, b.targets, loss_cfg_);
    const double B = static_cast<double>(b.images.size(0));
    Tensor loss = det.total * (1.0 / B);  // the reference back-propagates yo / batch_per_gpu
    double distill_value = 0;
    if (model_.translator) {
      if (!b.oracle.defined()) throw std::runtime_error("train: distillation needs oracle targets (--oracle-cache)");
      auto R = model_.translator->forward(out.feats, {b.oracle.size(2), b.oracle.size(3)});
      Tensor d = add(add(nn::reconstruction_loss(R[0], b.oracle), nn::reconstruction_loss(R[1], b.oracle)),
                     nn::reconstruction_loss(R[2], b.oracle));
      if (model_.colmap) d = add(d, nn::reconstruction_loss(model_.colmap->reconstruct(b.oracle), b.oracle));
      distill_value = d.item();
      loss = add(loss, d);
    }
    double value = loss.item();
    if (opt_.loss_injection) value += opt_.loss_injection(epoch, it);
    if (!std::isfinite(value)) {
      // The weights are still those before this step; restore the buffers too.
      for (size_t i = 0; i < buffers.size(); ++i) buffers[i].second.copy_(buffers_before[i]);
      bar.finish();
      const std::string saved = save_on_nan_stop();
      throw std::runtime_error("train: loss is " + std::string(std::isnan(value) ? "NaN" : "Inf") + " at epoch " +
                               std::to_string(epoch + 1) + ", iteration " + std::to_string(it + 1) +
                               " (box " + std::to_string(det.box) + ", cls " + std::to_string(det.cls) + ", dfl " +
                               std::to_string(det.dfl) + ", distill " + std::to_string(distill_value) +
                               "); stopped, " + saved);
    }
    loss.backward();
    if (opt_.grad_clip > 0) clip_grad_norm(params, opt_.grad_clip);
    sched_.apply(*optim_, step_);
    optim_->step();
    ++step_;
    if (blend_ema_) blend_ema_->update(model_.yolo->state_dict(), step_);
    if (model_ema_) model_ema_->update(model_.yolo->state_dict());
    if (opt_.after_step) opt_.after_step(epoch, it, params);
    box.add(det.box);
    cls.add(det.cls);
    dfl.add(det.dfl);
    dist.add(distill_value);
    char post[160];
    std::snprintf(post, sizeof post, "box %.4g cls %.4g dfl %.4g distill %.4g total %.4g", box.value(), cls.value(),
                  dfl.value(), dist.value(), box.value() + cls.value() + dfl.value() + dist.value());
    bar.set_postfix(post);
    bar.update(it + 1);
  }
  bar.finish();
  s.box = box.value();
  s.cls = cls.value();
  s.dfl = dfl.value();
  s.distill = dist.value();
}

void Run::validate(EpochSummary& s) {
  // With ultralytics' ModelEMA the shadow is what gets validated.
  std::vector<Tensor> live_copy;
  nn::NamedTensors live = model_.yolo->state_dict();
  if (model_ema_) {
    for (auto& [k, t] : live) live_copy.push_back(t.clone());
    for (size_t i = 0; i < live.size(); ++i) live[i].second.copy_(model_ema_->shadow()[i].second);
  }
  model_.train(false);
  NoGradGuard no_grad;
  val_src_->start_epoch(0);
  DetectionMetrics metrics;
  RunningMean vbox, vcls, vdfl, vdist, vcos;
  nn::NmsOptions nms;
  nms.conf = 0.001f;
  nms.iou = static_cast<float>(opt_.val_iou);
  nms.multi_label = true;
  TrainBatch b;
  Progress bar("val", val_src_->batches_per_epoch());
  int64_t done = 0;
  while (val_src_->next(b)) {
    nn::YoloV8Output out = model_.yolo->forward(b.images);
    DetectionLossResult det = detection_loss(out.maps, b.targets, loss_cfg_);
    vbox.add(det.box);
    vcls.add(det.cls);
    vdfl.add(det.dfl);
    if (model_.translator && b.oracle.defined()) {
      auto R = model_.translator->forward(out.feats, {b.oracle.size(2), b.oracle.size(3)});
      Tensor d = add(add(nn::reconstruction_loss(R[0], b.oracle), nn::reconstruction_loss(R[1], b.oracle)),
                     nn::reconstruction_loss(R[2], b.oracle));
      vdist.add(d.item());
      vcos.add(mean_cosine(R[0], b.oracle));
    }
    auto dets = nn::non_max_suppression(out.y, nms);
    const double S = static_cast<double>(b.images.size(2)), W = static_cast<double>(b.images.size(3));
    for (size_t i = 0; i < dets.size(); ++i) {
      std::vector<Prediction> preds;
      for (const auto& d : dets[i]) preds.push_back({{d.x1, d.y1, d.x2, d.y2}, d.conf, d.cls});
      std::vector<Label> labels;
      for (const TargetBox& t : b.targets)
        if (t.batch_index == static_cast<int64_t>(i))
          labels.push_back({{(t.cx - t.w / 2) * W, (t.cy - t.h / 2) * S, (t.cx + t.w / 2) * W, (t.cy + t.h / 2) * S}, t.cls});
      metrics.add_image(preds, labels);
    }
    bar.update(++done);
  }
  bar.finish();
  ApResult r = metrics.compute();
  s.precision = r.mp;
  s.recall = r.mr;
  s.map50 = r.map50;
  s.map50_95 = r.map50_95;
  s.val_box = vbox.value();
  s.val_cls = vcls.value();
  s.val_dfl = vdfl.value();
  s.val_distill = vdist.value();
  s.val_cos = vcos.value();
  s.fitness = 0.1 * r.map50 + 0.9 * r.map50_95;
  std::fprintf(stderr, "%22s%11s%11s%11s%11s%11s%11s\n", "Class", "Images", "Box(P", "R", "mAP50", "mAP50-95)", "cos(R1,O)");
  std::fprintf(stderr, "%22s%11lld%11.3g%11.3g%11.3g%11.3g%11.3g\n", "all", static_cast<long long>(metrics.num_images()),
               r.mp, r.mr, r.map50, r.map50_95, s.val_cos);
  if (model_ema_)
    for (size_t i = 0; i < live.size(); ++i) live[i].second.copy_(live_copy[i]);
}

TrainResult Run::go() {
  if (opt_.resume) opt_ = resume_options(opt_);
  check_options(opt_);
  yaml_ = data::DataYaml::load(opt_.data);
  if (yaml_.names.empty()) throw std::runtime_error(opt_.data + ": no class names");
  if (opt_.distill && opt_.oracle_cache.empty())
    throw std::runtime_error("train: distillation needs --oracle-cache (or pass --no-distill)");
  dir_ = opt_.resume ? fs::path(opt_.out) : increment_run_dir(opt_.out, opt_.exist_ok);
  opt_.out = dir_.string();
  fs::create_directories(dir_ / "weights");
  remove_stale_temp_files();
  build_model();
  train_src_ = make_batch_source(opt_, "train", true);
  val_src_ = make_batch_source(opt_, yaml_.has_split("val") ? "val" : "train", false);
  optim_ = make_optimizer(opt_.optimizer, make_groups(model_, opt_));
  sched_ = WarmupCosine{opt_.warmup_iters, opt_.epochs * train_src_->batches_per_epoch(), 1e-6};
  if (opt_.ema == "blend") blend_ema_ = std::make_unique<BlendEma>(model_.yolo->state_dict());
  else if (opt_.ema == "model") model_ema_ = std::make_unique<ModelEma>(model_.yolo->state_dict());

  ResultsCsv csv(dir_ / "results.csv", kColumns);
  if (opt_.resume) {
    resume();
    csv.load_existing();
    csv.truncate_after_epoch(static_cast<double>(start_epoch_));
  } else {
    write_args_yaml((dir_ / "args.yaml").string(), opt_);
  }
  std::fprintf(stderr, "train: %s, %lld parameters; %lld train images, %lld batches/epoch; logging to %s\n",
               model_.yolo->arch().c_str(), static_cast<long long>(model_.yolo->num_parameters()),
               static_cast<long long>(train_src_->images()), static_cast<long long>(train_src_->batches_per_epoch()),
               dir_.string().c_str());
  TrainResult result;
  result.run_dir = dir_.string();
  result.last = (dir_ / "weights" / "last.safetensors").string();
  result.best = (dir_ / "weights" / "best.safetensors").string();
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t epoch = start_epoch_; epoch < opt_.epochs; ++epoch) {
    EpochSummary s;
    s.epoch = epoch + 1;
    train_epoch(epoch, s);
    require_finite_state(epoch);  // a finite loss does not make the last step's weights finite
    const bool validated = (epoch + 1) % std::max<int64_t>(opt_.val_period, 1) == 0 || epoch + 1 == opt_.epochs;
    if (validated) {
      validate(s);
    } else {  // not measured this epoch: NaN in results.csv, skipped by the plot
      const double nan = std::nan("");
      s.precision = s.recall = s.map50 = s.map50_95 = nan;
      s.val_box = s.val_cls = s.val_dfl = s.val_distill = s.val_cos = nan;
      s.fitness = -1;
    }
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const auto& g = optim_->groups();
    csv.append({static_cast<double>(epoch + 1), elapsed, s.box, s.cls, s.dfl, s.distill, s.precision, s.recall,
                s.map50, s.map50_95, s.val_box, s.val_cls, s.val_dfl, s.val_distill, s.val_cos, g[0].lr, g[1].lr,
                g[2].lr});
    plot_results((dir_ / "results.png").string(), csv.columns(), csv.rows());
    const bool improved = validated && s.fitness > best_fitness_;
    if (improved) {
      best_fitness_ = s.fitness;
      best_epoch_ = epoch + 1;
    }
    save_checkpoint(epoch + 1, improved);
    result.epochs.push_back(s);
  }
  ensure_best_exists();
  std::fprintf(stderr, "train: %lld epochs done; results saved to %s (results.csv, results.png, weights/)\n",
               static_cast<long long>(opt_.epochs - start_epoch_), dir_.string().c_str());
  return result;
}

}  // namespace

TrainResult train(const TrainOptions& opt) {
  Run run(opt);
  return run.go();
}

}  // namespace auxft::train
