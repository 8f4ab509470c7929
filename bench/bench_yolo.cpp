// bench_yolo: YOLOv8 speed of our engine next to PyTorch, measured in the same run.
//
// Prints, for 1 and 2 threads:
//   - eval-mode forward ms/image at 640x640, batch 1, under no-grad;
//   - the same forward through the frozen runtime (export/frozen_model.h:
//     BatchNorm folded into the convs, no tape, activations freed at their
//     last use), as `auxft predict` runs an exported model, and its ratio to
//     torch's eval forward;
//   - train-mode forward + backward ms/image at 672x672, batch 4 (loss =
//     sum of the three maps' means);
// each as the median of several runs after a warm-up, next to the same
// measurement of the PyTorch reference model (tests/nn/ref/yolov8_ref.py:
// our own torch YOLOv8, torch.set_num_threads(n), no_grad, oneDNN on), run
// as a subprocess with OPENBLAS_NUM_THREADS=n / OMP_NUM_THREADS=n and
// LD_PRELOAD=libtcmalloc_minimal.so.4 when present, and the ratio ours/torch.
// Both run with OMP_WAIT_POLICY=PASSIVE unless it is set (see main).
//
// Usage: bench_yolo [--scale n] [--iters 5] [--train-iters 3] [--threads 1,2]
//                   [--no-torch] [--python /usr/bin/python3] [--quick]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <string>
#include <vector>

#include "bench/bench_torch.h"
#include "core/autograd/grad_mode.h"
#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "export/fold_bn.h"
#include "export/frozen_model.h"
#include "nn/yolo/yolov8.h"

namespace {
using namespace auxft;
using bench::fmt_ms;
using bench::fmt_ratio;
using bench::json_number;
using bench::now_s;

double median_ms(int runs, const std::function<void()>& f) {
  f();  // warm-up (allocator caches, anchors)
  std::vector<double> t;
  for (int i = 0; i < runs; ++i) {
    const double t0 = now_s();
    f();
    t.push_back((now_s() - t0) * 1000.0);
  }
  std::sort(t.begin(), t.end());
  if (t.size() > 1) std::fprintf(stderr, "  runs: best %.1f ms, median %.1f ms, worst %.1f ms\n", t.front(), t[t.size() / 2], t.back());
  return t[t.size() / 2];
}

struct Times {
  double eval_ms = -1, frozen_ms = -1, train_ms = -1;  // per image
};

Times bench_ours(char scale, int threads, int iters, int train_iters) {
  set_num_threads(threads);
  nn::YoloV8 model({scale, 80, 0, true});
  Generator gen(1);
  Times t;
  model.eval();
  const Tensor x = Tensor::rand({1, 3, 640, 640}, gen);
  t.eval_ms = median_ms(iters, [&] {
    NoGradGuard ng;
    model.forward(x);
  });
  // The frozen runtime of the same weights (eval BatchNorm folded), without a Translator.
  exporting::FrozenModel frozen(
      exporting::build_frozen_graph(exporting::fold_batchnorm(model.state_dict()), 80, nn::ResampleRule::reference));
  t.frozen_ms = median_ms(iters, [&] { frozen.run(x, false); });
  if (train_iters > 0) {
    model.train();
    const Tensor xb = Tensor::rand({4, 3, 672, 672}, gen);
    t.train_ms = median_ms(train_iters, [&] {
                   model.zero_grad();
                   const std::vector<Tensor> maps = model.forward(xb).maps;
                   Tensor loss = mean(maps[0]);
                   for (size_t i = 1; i < maps.size(); ++i) loss = add(loss, mean(maps[i]));
                   loss.backward();
                 }) /
                 4.0;
  }
  return t;
}

Times bench_torch(const std::string& python, char scale, int threads, int iters, int train_iters) {
  const std::string cmd = bench::torch_env(threads) + " " + python + " " AUXFT_SOURCE_DIR "/tests/nn/ref/yolov8_ref.py bench --scale " +
                          std::string(1, scale) + " --threads " + std::to_string(threads) + " --iters " +
                          std::to_string(iters) + " --train-iters " + std::to_string(train_iters);
  Times t;
  const std::string out = bench::run_capture(cmd);
  if (out.empty()) return t;
  t.eval_ms = json_number(out, "eval_ms");
  t.train_ms = json_number(out, "train_ms_per_image");
  return t;
}

}  // namespace

int main(int argc, char** argv) {
  bench::ensure_passive_wait_policy(argv);
  char scale = 'n';
  int iters = 5, train_iters = 3;
  bool torch = true;
  std::vector<int> threads = {1, 2};
  std::string python = bench::default_python();
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&] { return bench::option_value(argc, argv, i, "bench_yolo"); };
    if (a == "--scale") scale = next()[0];
    else if (a == "--iters") iters = std::atoi(next().c_str());
    else if (a == "--train-iters") train_iters = std::atoi(next().c_str());
    else if (a == "--no-torch") torch = false;
    else if (a == "--python") python = next();
    else if (a == "--quick") iters = 1, train_iters = 1;
    else if (a == "--threads") threads = bench::parse_thread_list(next(), "bench_yolo");
    else {
      std::printf("usage: bench_yolo [--scale n] [--iters 5] [--train-iters 3] [--threads 1,2] [--no-torch] "
                  "[--python PATH] [--quick]\n");
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }
  std::printf("OMP_WAIT_POLICY=%s\n", bench::wait_policy());
  std::printf("YOLOv8%c nc=80; eval: forward ms/image at 640, batch 1 (frozen: BN folded, no tape); train: "
              "forward+backward ms/image at 672, batch 4; median of %d / %d runs; ratios ours/torch\n",
              scale, iters, train_iters);
  std::printf("%-8s %10s %10s %7s %11s %7s   %10s %11s %7s\n", "threads", "eval ours", "eval torch", "ratio",
              "eval frozen", "ratio", "train ours", "train torch", "ratio");
  for (int t : threads) {
    const Times ours = bench_ours(scale, t, iters, train_iters);
    const Times ref = torch ? bench_torch(python, scale, t, iters, train_iters) : Times{};
    std::printf("%-8d %10s %10s %7s %11s %7s   %10s %11s %7s\n", t, fmt_ms(ours.eval_ms).c_str(),
                fmt_ms(ref.eval_ms).c_str(), fmt_ratio(ours.eval_ms, ref.eval_ms).c_str(), fmt_ms(ours.frozen_ms).c_str(),
                fmt_ratio(ours.frozen_ms, ref.eval_ms).c_str(), fmt_ms(ours.train_ms).c_str(), fmt_ms(ref.train_ms).c_str(),
                fmt_ratio(ours.train_ms, ref.train_ms).c_str());
    std::fflush(stdout);
  }
  return 0;
}
