// The data-parallel parts of the trainer's run (train/run.h), used when
// started by mpirun with N > 1 ranks (docs/train.md, "Data-parallel
// training"): the step's forward/backward with the global loss
// normalisation and the bucketed gradient all-reduce, the identical start
// (rank 0's state broadcast), the run directory and the configuration check.
#include <sstream>

#include "nn/layers.h"
#include "train/ddp_config.h"
#include "train/run.h"

namespace auxft::train::detail {
namespace {

void broadcast_tensors(const dist::ProcessGroup& g, const nn::NamedTensors& tensors) {
  for (const auto& [name, t] : tensors) {
    if (!t.is_contiguous()) throw std::logic_error("ddp: '" + name + "' is not contiguous");
    g.broadcast(t.raw_data(), static_cast<size_t>(t.numel()) * dtype_size(t.dtype()));
  }
}

// Rank 0's optimizer state (only the slots it has used) on every rank.
void broadcast_optimizer_state(const dist::ProcessGroup& g, Optimizer& optim) {
  std::vector<std::pair<std::string, Tensor>> state;
  if (g.is_main()) state = optim.state();
  std::string header;
  for (const auto& [name, t] : state) {
    header += name + " " + std::to_string(static_cast<int>(t.dtype()));
    for (int64_t d : t.shape()) header += " " + std::to_string(d);
    header += "\n";
  }
  g.broadcast(header);
  if (!g.is_main()) {
    std::istringstream in(header);
    std::string line;
    while (std::getline(in, line)) {
      std::istringstream f(line);
      std::string name;
      int dt = 0;
      f >> name >> dt;
      Shape shape;
      for (int64_t d; f >> d;) shape.push_back(d);
      state.emplace_back(name, Tensor::empty(shape, static_cast<DType>(dt)));
    }
  }
  for (auto& [name, t] : state) {
    if (!t.is_contiguous()) t = t.contiguous_copy();
    g.broadcast(t.raw_data(), static_cast<size_t>(t.numel()) * dtype_size(t.dtype()));
  }
  if (!g.is_main()) optim.load_state(state);
}

}  // namespace

void freeze_batch_norm(TrainingModel& m) {
  std::vector<nn::Module*> roots{m.yolo.get(), m.translator.get(), m.colmap.get()};
  for (nn::Module* root : roots) {
    if (!root) continue;
    for (auto& [name, mod] : root->named_modules())
      if (dynamic_cast<nn::BatchNorm2d*>(mod)) mod->train(false);
  }
}

// Rank 0 resolves (increments) the run directory; the others take its name.
void Run::resolve_run_dir() {
  std::string dir;
  if (world_.is_main())
    dir = (opt_.resume ? fs::path(opt_.out) : util::increment_run_dir(run_dir_base(opt_), opt_.exist_ok)).string();
  world_.broadcast(dir);
  dir_ = dir;
  opt_.out = dir_.string();
}

void Run::check_same_config() {
  if (world_.size() == 1) return;
  const std::vector<std::string> all = world_.allgather(encode_digest(config_digest(opt_, train_src_->images())));
  if (!world_.is_main()) return;
  std::vector<ConfigDigest> digests;
  for (const std::string& s : all) digests.push_back(decode_digest(s));
  const std::string mismatch = compare_digests(digests);
  if (!mismatch.empty()) world_.abort("train: " + mismatch);
}

// Every rank starts from rank 0's model, EMA, optimizer state and counters.
void Run::broadcast_state() {
  if (world_.size() == 1) return;
  broadcast_tensors(world_, model_.state_dict());
  broadcast_tensors(world_, ema_->shadow());
  broadcast_optimizer_state(world_, *optim_);
  int64_t counters[] = {start_epoch_, saved_epoch_, step_, best_epoch_, ema_->updates()};
  world_.broadcast(counters, sizeof counters);
  start_epoch_ = counters[0], saved_epoch_ = counters[1], step_ = counters[2], best_epoch_ = counters[3];
  if (ema_->keeps_update_count()) ema_->set_updates(counters[4]);
  world_.broadcast(&best_fitness_, sizeof best_fitness_);
  std::vector<Tensor> trained;
  for (const Tensor& p : params_)
    if (p.requires_grad()) trained.push_back(p);
  reducer_ = std::make_unique<GradientReducer>(world_, trained, opt_.ddp_bucket_mb);
}

// One step's forward and backward over the global batch, this rank holding
// its share b (null when the share is empty). The losses are normalised as
// one process would normalise the whole batch: the detection losses by the
// target-score sum over all ranks, the distillation mean over all images.
// With the gradients averaged over the N ranks, rank r's loss is scaled by
//   det: N * max(s_r, 1) / max(sum s, 1)      distill: N * n_r / sum n
// so the average is exactly the one-process gradient (up to float rounding).
NamedValues Run::ddp_forward_backward(const TrainBatch* b, int64_t epoch, int64_t it) {
  ModelLoss loss;
  if (b) loss = model_.loss(*b);
  const double n_r = b ? static_cast<double>(b->images.size(0)) : 0.0;
  const double s_r = b ? std::max(loss.target_score_sum, 1.0) : 0.0;
  double sums[6] = {b ? loss.target_score_sum : 0.0, n_r, 0, 0, 0, 0};
  for (int i = 0; b && i < 3; ++i) sums[2 + i] = loss.items[static_cast<size_t>(i)].second * s_r;
  if (b && model_.translator) sums[5] = loss.items[3].second * n_r;
  world_.allreduce_sum(sums, 6);  // also: every rank sees a non-finite loss of any rank
  const double S = std::max(sums[0], 1.0);
  NamedValues items = {{"box", sums[2] / S}, {"cls", sums[3] / S}, {"dfl", sums[4] / S}};
  if (model_.translator) items.emplace_back("distill", sums[1] > 0 ? sums[5] / sums[1] : 0.0);
  double value = 0;
  for (const auto& kv : items) value += kv.second;
  if (hooks_.on_loss) hooks_.on_loss(epoch, it, value);
  if (!std::isfinite(value)) stop_on_non_finite_loss(value, items, epoch, it);
  const auto t0 = std::chrono::steady_clock::now();
  reducer_->begin_step();
  if (b) {
    const double N = static_cast<double>(world_.size());
    const double f_det = N * s_r / S, f_dist = N * n_r / sums[1];  // sums[1] >= n_r > 0
    GradReadyHookGuard hook([this](TensorImpl& leaf) { reducer_->on_grad_ready(leaf); });
    // total = det + distill: seeds f_dist on total and f_det - f_dist on det.
    run_backward({loss.total, loss.detection},
                 {Tensor::full(loss.total.shape(), f_dist, loss.total.dtype()),
                  Tensor::full(loss.detection.shape(), f_det - f_dist, loss.detection.dtype())});
  }
  backward_s_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  reducer_->finish();
  return items;
}

}  // namespace auxft::train::detail
