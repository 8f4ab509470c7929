// The trainer's loop: one step, one epoch, validation and the run (go). The
// model owns its loss (train/training_model.h); the columns of the progress
// bar, results.csv and the epoch summary come from its loss and metric names.
#include "train/trainer.h"

#include <optional>

#include "train/ddp_config.h"
#include "train/plot_batches.h"
#include "train/plot_labels.h"
#include "train/run.h"
#include "train/validator.h"
#include "util/run_dir.h"

namespace auxft::train {

double EpochSummary::value(const NamedValues& values, const std::string& name) {
  for (const auto& [n, v] : values)
    if (n == name) return v;
  throw std::out_of_range("EpochSummary: no value named '" + name + "'");
}

namespace detail {
namespace {

// results.csv: ultralytics' detect columns (ecosystem.md §1.5) with the
// model's losses and metrics in their places: epoch, time, train/<loss>_loss...,
// metrics/...(B), val/<loss>_loss..., val/<metric>..., lr/pg0..2.
std::vector<std::string> results_columns(const TrainingModel& model) {
  std::vector<std::string> c{"epoch", "time"};
  for (const std::string& n : model.loss_names()) c.push_back("train/" + n + "_loss");
  for (const char* m : {"metrics/precision(B)", "metrics/recall(B)", "metrics/mAP50(B)", "metrics/mAP50-95(B)"})
    c.push_back(m);
  for (const std::string& n : model.loss_names()) c.push_back("val/" + n + "_loss");
  for (const ModelMetric& m : model.metric_names()) c.push_back("val/" + m.name);
  for (const char* g : {"lr/pg0", "lr/pg1", "lr/pg2"}) c.push_back(g);
  return c;
}

// One results.csv row, in results_columns()' order.
std::vector<double> results_row(const EpochSummary& s, double elapsed, const std::vector<ParamGroup>& g) {
  std::vector<double> row{static_cast<double>(s.epoch), elapsed};
  for (const auto& kv : s.train_loss) row.push_back(kv.second);
  for (double m : {s.precision, s.recall, s.map50, s.map50_95}) row.push_back(m);
  for (const auto& kv : s.val_loss) row.push_back(kv.second);
  for (const auto& kv : s.val_metrics) row.push_back(kv.second);
  for (int i = 0; i < 3; ++i) row.push_back(g[i].lr);
  return row;
}

std::vector<std::string> metric_keys(const TrainingModel& model) {
  std::vector<std::string> keys;
  for (const ModelMetric& m : model.metric_names()) keys.push_back(m.name);
  return keys;
}

// ultralytics-style groups: pg0 weights (decayed), pg1 BN weights, pg2 biases
// (no decay unless decay_norm_and_bias), pg3 ColMap (2x lr, no decay, as the reference).
std::vector<ParamGroup> make_groups(const TrainingModel& m, const TrainOptions& opt) {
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

// Running means of named values, kept in the order of `names`; a name never
// added has mean 0.
class RunningMeans {
 public:
  explicit RunningMeans(const std::vector<std::string>& names) {
    for (const std::string& n : names) means_.push_back({n, 0.0, 0});
  }
  void add(const NamedValues& values) {
    for (const auto& [name, v] : values) find(name).add(v);
  }
  NamedValues values() const {
    NamedValues out;
    for (const Mean& m : means_) out.emplace_back(m.name, m.value());
    return out;
  }

 private:
  struct Mean {
    std::string name;
    double sum;
    int64_t n;
    void add(double v) { sum += v; ++n; }
    double value() const { return n ? sum / static_cast<double>(n) : 0.0; }
  };
  Mean& find(const std::string& name) {
    for (Mean& m : means_)
      if (m.name == name) return m;
    throw std::logic_error("train: the model logged '" + name + "', which is not among its names");
  }
  std::vector<Mean> means_;
};

NamedValues all_nan(const std::vector<std::string>& names) {
  NamedValues out;
  for (const std::string& n : names) out.emplace_back(n, std::nan(""));
  return out;
}

// "box 1.23 cls 4.56 dfl 7.89 distill 0.12 total 13.8": the running means and their sum.
std::string progress_postfix(const NamedValues& means) {
  std::string text;
  double total = 0;
  char buf[64];
  for (const auto& [name, v] : means) {
    std::snprintf(buf, sizeof buf, "%s %.4g ", name.c_str(), v);
    text += buf;
    total += v;
  }
  std::snprintf(buf, sizeof buf, "total %.4g", total);
  return text + buf;
}

// "box 1.500000, cls 2.000000, ...", as a NaN stop names the loss items.
std::string joined_items(const NamedValues& items) {
  std::string text;
  for (const auto& [name, v] : items) text += (text.empty() ? "" : ", ") + name + " " + std::to_string(v);
  return text;
}

}  // namespace

void BufferSnapshot::take(const nn::NamedTensors& buffers) {
  if (saved_.size() != buffers.size()) {
    saved_.clear();
    for (const auto& kv : buffers) saved_.push_back(kv.second.clone());
  } else {
    for (size_t i = 0; i < buffers.size(); ++i) saved_[i].copy_(buffers[i].second);
  }
  live_ = buffers;
}

void BufferSnapshot::restore() {
  for (size_t i = 0; i < live_.size(); ++i) live_[i].second.copy_(saved_[i]);
}

// One optimizer step, as llm.c's: zero the gradients, forward and loss,
// backward, (all-reduce), clip, update, EMA. Returns the logged loss items;
// a non-finite loss stops the run before anything is updated.
NamedValues Run::step(const TrainBatch* b, int64_t epoch, int64_t it) {
  optim_->zero_grad();
  if (saved_epoch_ == 0) bn_before_step_.take(model_.yolo->named_buffers());  // the forward updates them
  const NamedValues items = distributed() ? ddp_forward_backward(b, epoch, it) : forward_backward(*b, epoch, it);
  if (opt_.grad_clip > 0) clip_grad_norm(params_, opt_.grad_clip);
  sched_.apply(*optim_, step_);
  optim_->step();
  ++step_;
  ema_->update(model_.yolo->state_dict(), step_);  // every rank: the same weights give the same shadow
  return items;
}

NamedValues Run::forward_backward(const TrainBatch& b, int64_t epoch, int64_t it) {
  ModelLoss loss = model_.loss(b);
  double value = loss.total.item();
  if (hooks_.on_loss) hooks_.on_loss(epoch, it, value);
  if (!std::isfinite(value)) stop_on_non_finite_loss(value, loss.items, epoch, it);
  loss.total.backward();
  return loss.items;
}

// The weights are still those from before this step: nothing non-finite is saved.
void Run::stop_on_non_finite_loss(double loss, const NamedValues& items, int64_t epoch, int64_t it) {
  roll_back_failed_step();
  const std::string saved = save_on_nan_stop();
  throw std::runtime_error("train: loss is " + std::string(std::isnan(loss) ? "NaN" : "Inf") + " at epoch " +
                           std::to_string(epoch + 1) + ", iteration " + std::to_string(it + 1) + " (" +
                           joined_items(items) + "); stopped, " + saved);
}

// What the failing step changed, undone: the optimizer has not stepped, so
// only the BN statistics its forward updated. After a checkpoint nothing is
// saved on a stop (the checkpoint is the last good state, --resume restores
// it) and nothing needs undoing.
void Run::roll_back_failed_step() {
  if (saved_epoch_ == 0) bn_before_step_.restore();
}

void Run::train_epoch(int64_t epoch, EpochSummary& s) {
  set_training_mode(train_only_, model_);
  if (opt_.bn_eval) freeze_batch_norm(model_);
  train_src_->start_epoch(epoch);
  const int64_t nb = train_src_->batches_per_epoch();
  char label[64];
  std::snprintf(label, sizeof label, "%lld/%lld", static_cast<long long>(epoch + 1), static_cast<long long>(opt_.epochs));
  Progress bar(label, nb, "", world_.is_main() ? stderr : nullptr);
  RunningMeans means(model_.loss_names());
  TrainBatch b;
  for (int64_t it = 0; it < nb; ++it) {
    // Data-parallel: every rank takes all nb steps; one whose share ran out (the last partial batch) joins empty.
    const bool have = train_src_->next(b);
    if (!have && !distributed()) break;
    if (have && epoch == 0 && it < 3 && world_.is_main()) save_train_batch(dir_.string(), it, b, yaml_.names);
    means.add(step(have ? &b : nullptr, epoch, it));
    if (hooks_.on_batch_end) hooks_.on_batch_end(epoch, it, params_);
    bar.set_postfix(progress_postfix(means.values()));
    bar.update(it + 1);
  }
  bar.finish();
  s.train_loss = means.values();
}

void Run::validate(EpochSummary& s) {
  EmaSwapGuard validated_weights(*ema_, model_.yolo->state_dict());  // ModelEma: the shadow is validated
  model_.train(false);
  NoGradGuard no_grad;
  val_src_->start_epoch(0);
  RunningMeans losses(model_.loss_names()), model_metrics(metric_keys(model_));
  nn::NmsOptions nms;
  nms.conf = 0.001f;
  nms.iou = static_cast<float>(opt_.val_iou);
  nms.multi_label = opt_.val_multi_label;  // the reference: one label per box
  const bool final_epoch = s.epoch == opt_.epochs;  // ultralytics' plots of the final validation
  Validator metrics({nms, yaml_.names, final_epoch});
  TrainBatch b;
  Progress bar("val", val_src_->batches_per_epoch());
  int64_t done = 0;
  while (val_src_->next(b)) {
    ModelEvaluation ev = model_.evaluate(b);
    losses.add(ev.losses);
    model_metrics.add(ev.metrics);
    metrics.add_batch(ev.predictions, b);
    bar.update(++done);
    if (hooks_.on_val_batch_end) hooks_.on_val_batch_end(done);
  }
  bar.finish();
  ApResult r = metrics.compute();
  if (final_epoch) metrics.save_plots(dir_, r);
  s.precision = r.mp;
  s.recall = r.mr;
  s.map50 = r.map50;
  s.map50_95 = r.map50_95;
  s.val_loss = losses.values();
  s.val_metrics = model_metrics.values();
  s.fitness = 0.1 * r.map50 + 0.9 * r.map50_95;
  std::string header, row;
  char buf[64];
  for (const ModelMetric& m : model_.metric_names()) {
    std::snprintf(buf, sizeof buf, "%11s", m.label.c_str());
    header += buf;
    std::snprintf(buf, sizeof buf, "%11.3g", EpochSummary::value(s.val_metrics, m.name));
    row += buf;
  }
  std::fprintf(stderr, "%22s%11s%11s%11s%11s%11s%s\n", "Class", "Images", "Box(P", "R", "mAP50", "mAP50-95)",
               header.c_str());
  std::fprintf(stderr, "%22s%11lld%11.3g%11.3g%11.3g%11.3g%s\n", "all", static_cast<long long>(metrics.num_images()),
               r.mp, r.mr, r.map50, r.map50_95, row.c_str());
}

TrainResult Run::go() {
  if (opt_.resume) opt_ = resume_options(opt_);
  check_options(opt_);
  check_train_only(opt_);
  yaml_ = data::DataYaml::load(opt_.data, {.allow_outside_root = opt_.allow_outside_root});
  if (yaml_.names.empty()) throw std::runtime_error(opt_.data + ": no class names");
  resolve_teacher_options(opt_);  // online or cached teacher; --oracle from the cache (train/teacher_policy.h)
  check_global_batch(opt_.batch, world_.size());
  resolve_run_dir();
  if (world_.is_main()) {
    made_dir_ = !fs::exists(dir_);
    util::create_output_folder(dir_);  // a full or read-only disk: "<errno text> writing <dir>"
    util::create_output_folder(dir_ / "weights");
    lock_.emplace(util::RunLock::acquire(dir_, "run dir"));  // a second train of this run dir is refused here
    remove_stale_temp_files();
  }
  build_model();
  train_src_ = make_batch_source(opt_, "train", true, {world_.rank(), world_.size()});
  check_same_config();
  if (train_src_->batches_per_epoch() == 0)
    throw std::runtime_error(opt_.data + ": split 'train' has " + std::to_string(train_src_->images()) +
                             " images, fewer than --batch " + std::to_string(opt_.batch) +
                             ": the reference's drop_last leaves no training batch (use a smaller --batch or "
                             "--no-drop-last)");
  if (world_.is_main()) val_src_ = make_batch_source(opt_, yaml_.has_split("val") ? "val" : "train", false);
  optim_ = make_optimizer(opt_.optimizer, make_groups(model_, opt_));
  params_ = all_params(*optim_);
  opt_.warmup_iters = warmup_for_run(opt_, opt_.epochs * train_src_->batches_per_epoch(), world_.is_main());
  sched_ = WarmupCosine{opt_.warmup_iters, opt_.epochs * train_src_->batches_per_epoch(), 1e-6};
  EmaScope scope = ema_scope(train_only_, model_);
  scope.blend_bn_statistics = opt_.ema_blend_bn;
  ema_ = make_ema(opt_.ema, model_.yolo->state_dict(), scope);
  const bool main = world_.is_main();  // rank 0 alone validates and writes (results, plots, checkpoints)
  if (main && train_only_ != TrainOnly::all) std::fprintf(stderr, "%s\n", describe(train_only_, model_).c_str());

  ResultsCsv csv(dir_ / "results.csv", results_columns(model_));
  if (main && opt_.resume) {
    resume();
    csv.load_existing();
    csv.truncate_after_epoch(static_cast<double>(start_epoch_));
  } else if (main) {
    write_args_yaml((dir_ / "args.yaml").string(), opt_);
    plot_split_labels((dir_ / "labels.jpg").string(), opt_.data, "train", {.allow_outside_root = opt_.allow_outside_root});
  }
  broadcast_state();  // data-parallel: rank 0's model, EMA, optimizer state and counters everywhere
  if (main) std::fprintf(stderr, "train: %s, %lld parameters; %lld train images, %lld batches/epoch; logging to %s\n",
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
    if (!main) {  // the other ranks go on with the next epoch; its first all-reduce waits for rank 0
      result.epochs.push_back(s);
      if (stop_early(validated, epoch + 1)) break;
      continue;
    }
    if (validated) {
      validate(s);
    } else {  // not measured this epoch: NaN in results.csv, skipped by the plot
      s.precision = s.recall = s.map50 = s.map50_95 = std::nan("");
      s.val_loss = all_nan(model_.loss_names());
      s.val_metrics = all_nan(metric_keys(model_));
      s.fitness = -1;
    }
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    csv.append(results_row(s, elapsed, optim_->groups()));
    plot_results((dir_ / "results.png").string(), csv.columns(), csv.rows());
    const bool improved = validated && s.fitness > best_fitness_;
    if (improved) {
      best_fitness_ = s.fitness;
      best_epoch_ = epoch + 1;
    }
    save_checkpoint(epoch + 1, improved);
    save_period_copy(epoch + 1);
    result.epochs.push_back(s);
    if (stop_early(validated, epoch + 1)) break;
  }
  if (reducer_) reducer_->gather();  // collective: the job's all-reduce timing for the summary
  if (!main) return result;
  ensure_best_exists();
  if (reducer_) std::fprintf(stderr, "%s; backward %.1f ms per step\n", reducer_->summary().c_str(),
                             1e3 * backward_s_ / static_cast<double>(std::max<int64_t>(reducer_->stats().steps, 1)));
  std::fprintf(stderr, "train: %lld epochs done; results saved to %s (results.csv, results.png, weights/)\n",
               static_cast<long long>(result.epochs.size()), dir_.string().c_str());
  return result;
}

}  // namespace detail

TrainResult train(const TrainOptions& opt, const TrainHooks& hooks) {
  detail::Run run(opt, hooks);
  try {
    return run.go();
  } catch (...) {
    run.remove_unused_run_dir();
    throw;
  }
}

}  // namespace auxft::train
