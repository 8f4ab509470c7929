#include "train/trainer.h"

#include "train/run.h"

namespace auxft::train {
namespace detail {
namespace {

const std::vector<std::string> kColumns = {
    "epoch", "time", "train/box_loss", "train/cls_loss", "train/dfl_loss", "train/distill_loss",
    "metrics/precision(B)", "metrics/recall(B)", "metrics/mAP50(B)", "metrics/mAP50-95(B)", "val/box_loss",
    "val/cls_loss", "val/dfl_loss", "val/distill_loss", "val/cos_sim", "lr/pg0", "lr/pg1", "lr/pg2"};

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

}  // namespace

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

}  // namespace detail

TrainResult train(const TrainOptions& opt) {
  detail::Run run(opt);
  return run.go();
}

}  // namespace auxft::train
