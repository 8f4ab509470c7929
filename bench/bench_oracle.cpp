// bench_oracle: oracle throughput at the cache-oracle image size.
//
// Prints, at the current thread count (OMP_NUM_THREADS):
//   - DINOv2 ViT-S/14 images/s at 672x672 (batch 1 and 2) and the achieved
//     GFLOP/s against the 196.9 GFLOP per image of dinov2.md §6 (MACs x 2 of
//     the linear layers, patch conv and the two attention products);
//   - the share of the stages that are not GEMMs, measured alone on the same
//     shapes: GELU on (2305, 1536) and the two LayerNorms on (2305, 384), x12;
//   - the built-in oracle's ms per 672 image.
// Weights are a seeded random init: speed does not depend on the values.
// Each number is the median of several timed runs after a warm-up run.
// Usage: bench_oracle [--quick]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <utility>
#include <functional>
#include <vector>

#include "core/autograd/grad_mode.h"
#include "core/kernels/gemm.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "nn/dinov2.h"
#include "oracle/oracle_builtin.h"

namespace {

using namespace auxft;

int g_runs = 3;

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Process CPU seconds (all threads): on a shared machine this tracks the
// work done far better than the wall clock does.
double cpu_s() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) + 1e-9 * static_cast<double>(t.tv_nsec);
}

double g_last_cpu = 0;  // CPU seconds of the median-wall run of the last median_time call

double median_time(const std::function<void()>& f, int runs) {
  f();
  std::vector<std::pair<double, double>> t;  // wall, cpu
  for (int i = 0; i < runs; ++i) {
    const double t0 = now_s(), c0 = cpu_s();
    f();
    t.emplace_back(now_s() - t0, cpu_s() - c0);
  }
  std::sort(t.begin(), t.end());
  g_last_cpu = t[t.size() / 2].second;
  return t[t.size() / 2].first;
}

// dinov2.md §6 FLOPs (2 x MACs) for a g x g grid.
double dinov2_gflop(int64_t g) {
  const double T = 1.0 + g * g, D = 384, Hd = 1536;
  const double patch = D * 3 * 14 * 14 * g * g;
  const double block = 3 * D * D * T + 2 * D * T * T + D * D * T + 2 * Hd * D * T;
  return 2.0 * (patch + 12 * block) / 1e9;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && std::strcmp(argv[1], "--quick") == 0) g_runs = 1;
  NoGradGuard no_grad;
  Generator gen(7);
  std::printf("bench_oracle: %d threads, GEMM backend %s\n", num_threads(), gemm_backend_name());

  nn::DinoV2 model({}, &gen);
  const double gflop = dinov2_gflop(48);
  for (int64_t B : {1, 2}) {
    const Tensor x = Tensor::randn({B, 3, 672, 672}, gen);
    const double t = median_time([&] { model.forward_features(x, false); }, g_runs);
    std::printf("dinov2-vits14 672x672 batch %lld: %.3f images/s (%.2f s/image wall, %.2f CPU-s/image; %.1f GFLOP/s "
                "of %.1f GFLOP/image)\n",
                static_cast<long long>(B), B / t, t / B, g_last_cpu / B, gflop * B / t, gflop);
  }
  {
    const Tensor u = Tensor::randn({2305, 1536}, gen), h = Tensor::randn({2305, 384}, gen);
    const Tensor w = Tensor::ones({384}), b = Tensor::zeros({384});
    const double tg = median_time([&] { gelu(u); }, g_runs);
    const double tl = median_time([&] { layer_norm(h, w, b, 1e-6); }, g_runs);
    std::printf("  per 672 image, x12 blocks, wall: gelu %.3f s, layer_norm x2 %.3f s\n", 12 * tg, 24 * tl);
  }
  oracle::BuiltinOracle builtin;
  const Tensor x01 = Tensor::rand({1, 3, 672, 672}, gen);
  const double tb = median_time([&] { builtin.compute(x01); }, std::max(g_runs, 5));
  std::printf("builtin oracle 672x672: %.1f ms/image wall, %.1f CPU-ms\n", tb * 1e3, g_last_cpu * 1e3);
  return 0;
}
