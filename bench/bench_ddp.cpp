// Data-parallel training-step benchmark (issue 13, item 5; docs/distributed.md,
// "Scaling"). Run it under mpirun: every rank runs bench_train's step
// (YOLOv8n, 31 classes, + the 3x3 Translator; train-mode forward, loss = sum
// of the head maps' means + MSE + L1 of R1..R3 against a fixed random oracle
// target, backward, Adam) on its local batch = global batch / N, and the
// gradients are summed over the ranks by ONE blocking MPI_Allreduce of the
// flat float32 gradient buffer after backward, then scaled by 1/N. The
// all-reduce is therefore fully exposed here: its time is the upper bound of
// what overlapping it with backward (train/, bucketed MPI_Iallreduce) can
// hide. Rank 0 prints the median over --iters steps of the slowest rank's
// forward, backward, wait for the slowest rank, all-reduce (copy in/out
// included) and Adam times, the
// step, ms/image at the global batch, the parameter count and gradient bytes.
//
//   build/bench/bench_ddp --imgsz 320 --batch 16 --threads 2                       # 1 rank x 2 threads
//   OMP_NUM_THREADS=1 mpirun --allow-run-as-root --oversubscribe -np 2 \
//       build/bench/bench_ddp --imgsz 320 --batch 16 --threads 1                   # 2 ranks x 1 thread
//   build/bench/bench_ddp --params                                                  # parameter count only
// scripts/bench_ddp.sh runs both layouts at 320 b16 and 672 b4.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include "core/kernels/parallel.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "dist/process_group.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "train/optimizer.h"

using namespace auxft;

namespace {

struct Options {
  int imgsz = 320, batch = 16, threads = 1, iters = 3;
  bool params_only = false;
};

double now_ms() {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const auto next = [&]() -> int {
      if (i + 1 >= argc) throw std::invalid_argument(a + " needs a value");
      return std::atoi(argv[++i]);
    };
    if (a == "--imgsz") o.imgsz = next();
    else if (a == "--batch") o.batch = next();
    else if (a == "--threads") o.threads = next();
    else if (a == "--iters") o.iters = next();
    else if (a == "--params") o.params_only = true;
    else throw std::invalid_argument("unknown option " + a + " (--imgsz, --batch, --threads, --iters, --params)");
  }
  if (o.imgsz <= 0 || o.batch <= 0 || o.threads <= 0 || o.iters <= 0)
    throw std::invalid_argument("--imgsz, --batch, --threads and --iters must be positive");
  return o;
}

// The slowest rank's value of each phase (ms), so that rank 0 reports the step's critical path.
std::vector<double> max_over_ranks(const std::vector<double>& ms) {
  std::vector<int64_t> us(ms.size());
  for (size_t i = 0; i < ms.size(); ++i) us[i] = static_cast<int64_t>(ms[i] * 1e3);
  dist::world().allreduce_max(us.data(), us.size());
  std::vector<double> out(ms.size());
  for (size_t i = 0; i < ms.size(); ++i) out[i] = static_cast<double>(us[i]) * 1e-3;
  return out;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

int run(const Options& o) {
  const dist::ProcessGroup& g = dist::world();
  if (o.batch % g.size() != 0)
    throw std::invalid_argument("global batch " + std::to_string(o.batch) + " does not divide over " +
                                std::to_string(g.size()) + " ranks");
  const int local = o.batch / g.size();
  set_num_threads(o.threads);
  nn::YoloV8Options yo;
  yo.nc = 31;
  auto model = std::make_shared<nn::YoloV8>(yo);
  Generator gen(0);  // the same seed on every rank: identical initial weights, as after DDP's broadcast
  auto tr = std::make_shared<nn::Translator>(nn::TranslatorConfig{}, &gen);
  std::vector<Tensor> params;
  int64_t detector = 0, translator = 0;
  for (auto& [n, p] : model->named_parameters(true)) params.push_back(p), detector += p.numel();
  for (auto& [n, p] : tr->named_parameters(true)) params.push_back(p), translator += p.numel();
  const int64_t total = detector + translator;
  if (g.is_main())
    std::printf("parameters: YOLOv8n (31 classes) %lld + Translator 3x3 %lld = %lld; float32 gradients %.2f MB\n",
                static_cast<long long>(detector), static_cast<long long>(translator), static_cast<long long>(total),
                4.0 * static_cast<double>(total) / 1e6);
  if (o.params_only) return 0;

  train::Adam opt({{"all", params, 1e-3, 1e-4, 1e-3, 1e-4}});
  model->train();
  Generator data_gen(1 + static_cast<uint64_t>(g.rank()));  // each rank its own shard of the batch
  const int grid = (o.imgsz + 7) / 14;
  const Tensor x = Tensor::rand({local, 3, o.imgsz, o.imgsz}, data_gen);
  const Tensor target = Tensor::randn({local, 384, grid, grid}, data_gen);
  std::vector<float> flat(static_cast<size_t>(total));
  const float inv_n = 1.0f / static_cast<float>(g.size());

  // One step; returns {forward, backward, wait, all-reduce, adam} ms of this rank
  // (wait: a barrier before the all-reduce, so that the all-reduce time is the
  // exchange itself and the ranks' imbalance shows apart).
  auto step = [&]() -> std::vector<double> {
    const double t0 = now_ms();
    opt.zero_grad();
    nn::YoloV8Output out = model->forward(x);
    Tensor loss = mean(out.maps[0]);
    for (size_t i = 1; i < out.maps.size(); ++i) loss = add(loss, mean(out.maps[i]));
    for (const Tensor& r : tr->forward(out.feats, {grid, grid}))
      loss = add(loss, add(mse_loss(r, target), l1_loss(r, target)));
    const double t1 = now_ms();
    loss.backward();
    const double t2 = now_ms();
    g.barrier();
    const double t2w = now_ms();
    size_t off = 0;
    for (const Tensor& p : params) {
      const Tensor gr = p.grad();
      const size_t n = static_cast<size_t>(p.numel());
      if (gr.defined()) std::memcpy(flat.data() + off, gr.data<float>(), n * sizeof(float));
      else std::fill(flat.begin() + static_cast<std::ptrdiff_t>(off), flat.begin() + static_cast<std::ptrdiff_t>(off + n), 0.f);
      off += n;
    }
    g.allreduce_sum(flat.data(), flat.size());
    off = 0;
    for (const Tensor& p : params) {
      Tensor gr = p.grad();
      const size_t n = static_cast<size_t>(p.numel());
      if (gr.defined())
        for (size_t i = 0; i < n; ++i) gr.data<float>()[i] = flat[off + i] * inv_n;
      off += n;
    }
    const double t3 = now_ms();
    opt.step();
    const double t4 = now_ms();
    return {t1 - t0, t2 - t1, t2w - t2, t3 - t2w, t4 - t3};
  };
  step();  // warm-up
  std::vector<std::vector<double>> phases(5);
  std::vector<double> steps;
  for (int it = 0; it < o.iters; ++it) {
    g.barrier();  // steps start together, so the all-reduce time is the exchange plus the imbalance
    const double t0 = now_ms();
    const std::vector<double> ms = max_over_ranks(step());
    const double wall = max_over_ranks({now_ms() - t0})[0];
    for (size_t i = 0; i < 5; ++i) phases[i].push_back(ms[i]);
    steps.push_back(wall);
  }
  if (g.is_main()) {
    const double s = median(steps);
    std::printf("{\"ranks\": %d, \"threads\": %d, \"imgsz\": %d, \"global_batch\": %d, \"forward_ms\": %.1f, "
                "\"backward_ms\": %.1f, \"wait_ms\": %.1f, \"allreduce_ms\": %.1f, \"adam_ms\": %.1f, \"step_ms\": %.1f, "
                "\"ms_per_image\": %.1f}\n",
                g.size(), o.threads, o.imgsz, o.batch, median(phases[0]), median(phases[1]), median(phases[2]),
                median(phases[3]), median(phases[4]), s, s / o.batch);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    dist::init(&argc, &argv);
    return run(parse(argc, argv));
  } catch (const std::exception& e) {
    if (dist::world().size() > 1) dist::world().abort(std::string("bench_ddp: ") + e.what());
    std::fprintf(stderr, "bench_ddp: %s\n", e.what());
    return 1;
  }
}
