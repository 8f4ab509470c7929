// bench_oracle: oracle throughput at the cache-oracle image size, next to PyTorch.
//
// Prints, for each thread count of --threads (default 1 and 2):
//   - DINOv2 ViT-S/14 forward ms/image at 672x672, batch 1 (final norm
//     included), ours next to the torch ViT of the same shapes
//     (bench/ref/vit_ref.py: torch's own modules and attention), the ratio
//     ours/torch and each side's peak RSS. Each side runs in a fresh process
//     with OMP_NUM_THREADS=n OPENBLAS_NUM_THREADS=n (tcmalloc preloaded for
//     torch when installed), warm-up then the median of --iters forwards;
//     ours also reports its CPU-s/image and GFLOP/s against the 196.9 GFLOP
//     per image of dinov2.md §6 (MACs x 2 of the linear layers, patch conv
//     and the two attention products).
// Then, at the last thread count, in this process:
//   - batch 2 per image (skipped with --quick);
//   - the stages that are not GEMMs, alone on the same shapes: GELU on
//     (2305, 1536) and the two LayerNorms on (2305, 384), x12;
//   - the built-in oracle's ms per 672 image.
// Weights are a seeded random init: speed does not depend on the values.
// Both sides run with OMP_WAIT_POLICY=PASSIVE unless it is set.
//
// Usage: bench_oracle [--threads 1,2] [--iters 3] [--no-torch] [--quick] [--python PATH]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include "bench/bench_torch.h"
#include "core/autograd/grad_mode.h"
#include "core/kernels/gemm.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "nn/dinov2.h"
#include "oracle/oracle_builtin.h"

namespace {

using namespace auxft;
using bench::fmt_ms;
using bench::fmt_ratio;
using bench::json_number;

constexpr int kImgsz = 672;

// Process CPU seconds (all threads): on a shared machine this tracks the
// work done far better than the wall clock does.
double cpu_s() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

struct Timing {
  double wall_s, cpu_s;  // of the median-wall run
};

Timing median_time(const std::function<void()>& f, int runs) {
  f();  // warm-up
  std::vector<std::pair<double, double>> t;  // wall, cpu
  for (int i = 0; i < runs; ++i) {
    const double t0 = bench::now_s(), c0 = cpu_s();
    f();
    t.emplace_back(bench::now_s() - t0, cpu_s() - c0);
  }
  std::sort(t.begin(), t.end());
  return {t[t.size() / 2].first, t[t.size() / 2].second};
}

// dinov2.md §6 FLOPs (2 x MACs) for a g x g grid.
double dinov2_gflop(int64_t g) {
  const double T = 1.0 + g * g, D = 384, Hd = 1536;
  const double patch = D * 3 * 14 * 14 * g * g;
  const double block = 3 * D * D * T + 2 * D * T * T + D * D * T + 2 * Hd * D * T;
  return 2.0 * (patch + 12 * block) / 1e9;
}

// Our side of one comparison row, in this (fresh) process: prints one JSON line.
int run_ours(int threads, int iters) {
  set_num_threads(threads);
  Generator gen(7);
  nn::DinoV2 model({}, &gen);
  const Tensor x = Tensor::randn({1, 3, kImgsz, kImgsz}, gen);
  const Timing t = median_time([&] { model.forward_features(x, true); }, iters);
  std::printf("{\"ms_per_image\": %.3f, \"cpu_s_per_image\": %.3f, \"peak_rss_mb\": %.1f}\n", t.wall_s * 1e3, t.cpu_s,
              bench::peak_rss_mb());
  return 0;
}

struct Options {
  std::vector<int> threads = {1, 2};
  int iters = 3;
  bool torch = true, quick = false;
  std::string python = bench::default_python();
};

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&] { return bench::option_value(argc, argv, i, "bench_oracle"); };
    if (a == "--threads") o.threads = bench::parse_thread_list(next(), "bench_oracle");
    else if (a == "--iters") o.iters = std::max(1, std::atoi(next().c_str()));
    else if (a == "--no-torch") o.torch = false;
    else if (a == "--quick") o.quick = true, o.iters = 1;
    else if (a == "--python") o.python = next();
    else {
      std::printf("usage: bench_oracle [--threads 1,2] [--iters 3] [--no-torch] [--quick] [--python PATH]\n"
                  "  DINOv2 ViT-S/14 forward at 672 b1, ours vs the torch ViT of bench/ref/vit_ref.py, per thread count;\n"
                  "  --quick: 1 timed run each, no batch-2 line\n");
      std::exit(a == "--help" || a == "-h" ? 0 : 2);
    }
  }
  return o;
}

void compare(const Options& o) {
  const double gflop = dinov2_gflop(kImgsz / 14);
  std::printf("DINOv2 ViT-S/14 forward at %d, batch 1, median of %d (ms/image; peak RSS MiB; %.1f GFLOP/image)\n", kImgsz,
              o.iters, gflop);
  std::printf("%-8s %10s %10s %8s %10s %9s %10s %10s %s\n", "threads", "ours", "torch", "ratio", "ours CPU-s", "GFLOP/s",
              "ours RSS", "torch RSS", "torch attention");
  for (int t : o.threads) {
    const std::string n = std::to_string(t);
    const std::string ours = bench::run_capture(bench::thread_env(t, false) + " " + bench::self_exe() + " --one " + n +
                                                " --iters " + std::to_string(o.iters));
    std::string ref;
    if (o.torch)
      ref = bench::run_capture(bench::torch_env(t) + " " + o.python + " " AUXFT_SOURCE_DIR "/bench/ref/vit_ref.py --threads " +
                               n + " --imgsz " + std::to_string(kImgsz) + " --batch 1 --iters " + std::to_string(o.iters));
    const double a = json_number(ours, "ms_per_image"), b = o.torch ? json_number(ref, "ms_per_image") : -1;
    std::printf("%-8d %10s %10s %8s %10.2f %9.1f %10s %10s %s\n", t, fmt_ms(a).c_str(), fmt_ms(b).c_str(),
                fmt_ratio(a, b).c_str(), json_number(ours, "cpu_s_per_image"), a > 0 ? gflop / (a * 1e-3) : 0.0,
                fmt_ms(json_number(ours, "peak_rss_mb")).c_str(), fmt_ms(o.torch ? json_number(ref, "peak_rss_mb") : -1).c_str(),
                o.torch ? bench::json_string(ref, "attn").c_str() : "-");
    std::fflush(stdout);
  }
}

// The in-process details at the last thread count.
void details(const Options& o) {
  NoGradGuard no_grad;
  set_num_threads(o.threads.back());
  Generator gen(7);
  std::printf("details at %d threads, GEMM backend %s:\n", num_threads(), gemm_backend_name());
  if (!o.quick) {
    nn::DinoV2 model({}, &gen);
    const Tensor x = Tensor::randn({2, 3, kImgsz, kImgsz}, gen);
    const Timing t = median_time([&] { model.forward_features(x, false); }, o.iters);
    std::printf("  dinov2 672 batch 2: %.2f s/image wall, %.2f CPU-s/image\n", t.wall_s / 2, t.cpu_s / 2);
  }
  const Tensor u = Tensor::randn({2305, 1536}, gen), h = Tensor::randn({2305, 384}, gen);
  const Tensor w = Tensor::ones({384}), b = Tensor::zeros({384});
  const double tg = median_time([&] { gelu(u); }, o.iters).wall_s;
  const double tl = median_time([&] { layer_norm(h, w, b, 1e-6); }, o.iters).wall_s;
  std::printf("  per 672 image, x12 blocks, wall: gelu %.3f s, layer_norm x2 %.3f s\n", 12 * tg, 24 * tl);
  oracle::BuiltinOracle builtin;
  const Tensor x01 = Tensor::rand({1, 3, kImgsz, kImgsz}, gen);
  const Timing tb = median_time([&] { builtin.compute(x01); }, std::max(o.iters, 5));
  std::printf("  builtin oracle 672x672: %.1f ms/image wall, %.1f CPU-ms\n", tb.wall_s * 1e3, tb.cpu_s * 1e3);
}

}  // namespace

int main(int argc, char** argv) {
  bench::ensure_passive_wait_policy(argv);
  if (argc >= 5 && std::string(argv[1]) == "--one")  // internal: one timed side, in a fresh process
    return run_ours(std::atoi(argv[2]), std::atoi(argv[4]));
  const Options o = parse(argc, argv);
  std::printf("bench_oracle: OMP_WAIT_POLICY=%s\n", bench::wait_policy());
  compare(o);
  details(o);
  return 0;
}
