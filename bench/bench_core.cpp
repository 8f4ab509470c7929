// bench_core: the GEMM backend and conv2d on YOLOv8n / AuXFT shapes.
//
// Prints, at 1 and 2 threads:
//   - sgemm GFLOP/s of both single-thread kernels under core/kernels/gemm.h
//     (Eigen, our AVX-512 one) with gemm's thread split, on 1024^3, the GEMM
//     shapes the conv layers reduce to (forward M = OC, N = OH*OW, K =
//     C*KH*KW; dW and dx products) and the DINOv2 linears;
//   - conv2d forward and backward (dx + dW; dW only for the RGB stem, whose
//     input needs no gradient) GFLOP/s per layer at batch 1 and 4, and as a
//     % of the 1024^3 sgemm rate at the same thread count, re-timed right
//     before each conv run (paired; the machine is shared);
//   - an aggregate line: total FLOPs / total time over the layers.
// Each number is the median of several timed runs after a warm-up run.
// Usage: bench_core [--quick] [--gemm] [--only SUBSTR] [--threads N]
//   --quick: 2 timed runs instead of 7; --gemm: the GEMM table only (Eigen
//   and our AVX-512 kernel side by side); --only: just the conv layers whose
//   name contains SUBSTR (and the 1024^3 sgemm); --threads: that thread count
//   only (default: 2, then 1).
// On a shared machine, give it the CPUs first (see docs/performance.md):
//   setsid sh -c 'echo -20 > /proc/self/autogroup; exec build/bench/bench_core'
// otherwise a 2-thread wall-clock run mostly measures the other users.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <vector>

#include "core/autograd/grad_mode.h"
#include "core/autograd/tape.h"
#include "core/kernels/gemm.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"
#include "core/random.h"

namespace {

using namespace auxft;

int g_runs = 7;
const char* g_only = nullptr;  // conv-case name filter (--only)
bool g_gemm_only = false;      // --gemm: the GEMM table only

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

double time_once(const std::function<void()>& f) {
  const double t0 = now_s();
  f();
  return now_s() - t0;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// Median seconds of g_runs calls of f after one warm-up call.
double median_time(const std::function<void()>& f) {
  f();
  std::vector<double> t;
  for (int i = 0; i < g_runs; ++i) t.push_back(time_once(f));
  return median(t);
}

// GFLOP/s of gemm_f32_using(kernel, ...) on op(A) (M x K) * op(B) (K x N),
// operands stored as the transpose flags say.
double sgemm_gflops(GemmF32Kernel kernel, bool ta, bool tb, int64_t M, int64_t N, int64_t K) {
  Generator gen(1);
  Tensor a = ta ? Tensor::randn({K, M}, gen) : Tensor::randn({M, K}, gen);
  Tensor b = tb ? Tensor::randn({N, K}, gen) : Tensor::randn({K, N}, gen);
  Tensor c = Tensor::empty({M, N});
  const float *pa = a.data<float>(), *pb = b.data<float>();
  float* pc = c.data<float>();
  const int64_t lda = ta ? M : K, ldb = tb ? K : N;
  const double t =
      median_time([&] { gemm_f32_using(kernel, ta, tb, M, N, K, 1.f, pa, lda, pb, ldb, 0.f, pc, N); });
  return 2.0 * M * N * K / t / 1e9;
}

// The 1024^3 sgemm reference, re-timed right before every timed conv run:
// this machine is shared, and a paired reference keeps "% of sgemm" about
// the code rather than about what else was running at that second.
struct SgemmRef {
  Tensor a, b, c;
  SgemmRef() {
    Generator gen(2);
    a = Tensor::randn({1024, 1024}, gen);
    b = Tensor::randn({1024, 1024}, gen);
    c = Tensor::empty({1024, 1024});
  }
  double gflops_once() const {
    const double t = time_once([&] {
      gemm<float>(false, false, 1024, 1024, 1024, 1.f, a.data<float>(), 1024, b.data<float>(), 1024, 0.f,
                  c.data<float>(), 1024);
    });
    return 2.0 * 1024 * 1024 * 1024 / t / 1e9;
  }
};

struct Paired {
  double s;          // median seconds of the op
  double ratio;      // median over runs of (op GFLOP/s) / (sgemm GFLOP/s just before)
  double ref;        // median sgemm GFLOP/s over those runs
};

// before() runs untimed ahead of each call (e.g. recording the forward).
Paired paired_time(const SgemmRef& ref, double flops, const std::function<void()>& f,
                   const std::function<void()>& before = {}) {
  if (before) before();
  f();  // warm-up
  std::vector<double> t, ratio, refs;
  for (int i = 0; i < g_runs; ++i) {
    const double r = ref.gflops_once();
    if (before) before();
    t.push_back(time_once(f));
    refs.push_back(r);
    ratio.push_back(flops / t.back() / 1e9 / r);
  }
  return {median(t), median(ratio), median(refs)};
}

struct ConvCase {
  const char* name;
  int64_t C, OC, K, S, HW;  // in channels, out channels, kernel, stride, input size
  bool input_grad;          // false for the RGB stem
};

// YOLOv8n at 672x672 (spec/yolov8.md; @ = input resolution) and the AuXFT
// Translator's P3 conv.
const ConvCase kCases[] = {
    {"model.0 stem 3->16 k3s2 @672", 3, 16, 3, 2, 672, false},
    {"model.1 16->32 k3s2 @336", 16, 32, 3, 2, 336, true},
    {"model.2.m 16->16 k3 @168", 16, 16, 3, 1, 168, true},
    {"32->32 k3 @168", 32, 32, 3, 1, 168, true},
    {"model.3 32->64 k3s2 @168", 32, 64, 3, 2, 168, true},
    {"model.22.cv2.0 64->64 k3 @84", 64, 64, 3, 1, 84, true},
    {"128->128 k3 @42", 128, 128, 3, 1, 42, true},
    {"256->256 k3 @21", 256, 256, 3, 1, 21, true},
    {"model.2.cv1 1x1 32->32 @168", 32, 32, 1, 1, 168, true},
    {"model.4.cv1 1x1 64->64 @84", 64, 64, 1, 1, 84, true},
    {"model.4.cv2 1x1 128->64 @84", 128, 64, 1, 1, 84, true},
    {"model.8.cv2 1x1 384->256 @21", 384, 256, 1, 1, 21, true},
    {"model.9.cv2 1x1 512->256 @21", 512, 256, 1, 1, 21, true},
    {"translator 64->384 k3 @84", 64, 384, 3, 1, 84, true},
};

struct ConvTiming {
  double fwd_flops, bwd_flops;
  Paired fwd, bwd;
};

ConvTiming time_conv(const SgemmRef& ref, const ConvCase& c, int64_t N) {
  Generator gen(7);
  const int64_t P = c.K / 2, OH = (c.HW + 2 * P - c.K) / c.S + 1;
  Tensor x = Tensor::randn({N, c.C, c.HW, c.HW}, gen);
  Tensor w = mul_scalar(Tensor::randn({c.OC, c.C, c.K, c.K}, gen), 0.1);
  Tensor dout = Tensor::randn({N, c.OC, OH, OH}, gen);
  Conv2dParams p;
  p.stride = {c.S, c.S};
  p.padding = {P, P};
  ConvTiming r{};
  r.fwd_flops = 2.0 * N * c.OC * c.C * c.K * c.K * OH * OH;
  r.bwd_flops = r.fwd_flops * (c.input_grad ? 2.0 : 1.0);
  {
    NoGradGuard ng;
    r.fwd = paired_time(ref, r.fwd_flops, [&] { Tensor y = conv2d(x, w, Tensor(), p); });
  }
  // Backward (dx + dW as in training; the stem's image needs no dx): a
  // fresh forward is recorded, untimed, before each timed backward.
  x.requires_grad_(c.input_grad);
  w.requires_grad_(true);
  Tensor y;
  r.bwd = paired_time(ref, r.bwd_flops, [&] { y.backward(dout); },
                      [&] {
                        x.zero_grad();
                        w.zero_grad();
                        y = conv2d(x, w, Tensor(), p);
                      });
  return r;
}

// /proc/loadavg's first three fields: how busy the (shared) machine was.
std::string load_average() {
  std::FILE* f = std::fopen("/proc/loadavg", "r");
  if (!f) return "n/a";
  char buf[128] = {};
  const size_t n = std::fread(buf, 1, sizeof buf - 1, f);
  std::fclose(f);
  std::string s(buf, n);
  size_t end = 0;
  for (int field = 0; field < 3 && end != std::string::npos; ++field) end = s.find(' ', end + (field ? 1 : 0));
  return s.substr(0, end);
}

const char* pct(double ratio, char* buf) {
  std::snprintf(buf, 16, "%.0f%%", 100.0 * ratio);
  return buf;
}

void run_threads(int threads) {
  set_num_threads(threads);
  std::printf("\n## %d thread%s\n\n", threads, threads > 1 ? "s" : "");
  // ---- GEMM --------------------------------------------------------------
  // The conv GEMMs of YOLOv8n (forward/1x1: NN, M = OC, N = OH*OW, K =
  // C*KH*KW; dW: NT, OC x C*KH*KW x P; dx col: TN, C*KH*KW x P x OC), the
  // DINOv2 ViT-S/14 linears at 672 (2305 tokens x 384/1536, weights
  // transposed) and 1024^3. "% peak" is against the FMA peak of this Zen 5,
  // ~210 GFLOP/s per core (2 x 512-bit FMA per cycle), times the threads.
  std::printf(
      "| sgemm M x N x K (%d thr) | op | Eigen GFLOP/s | AVX-512 GFLOP/s | AVX-512 %% peak | gemm<float> |\n"
      "|---|---|---:|---:|---:|---|\n",
      threads);
  struct Shape {
    bool ta, tb;
    int64_t M, N, K;
  };
  const Shape gemm_shapes[] = {
      {false, false, 1024, 1024, 1024}, {false, false, 32, 28224, 144}, {false, false, 64, 7056, 576},
      {false, false, 128, 1764, 1152},  {false, false, 256, 441, 2304}, {false, false, 64, 7056, 128},
      {false, false, 384, 7056, 576},   {false, false, 16, 112896, 27}, {false, true, 32, 144, 28224},
      {false, true, 64, 576, 7056},     {false, true, 256, 2304, 441},  {false, true, 64, 64, 7056},
      {true, false, 144, 28224, 32},    {true, false, 576, 7056, 64},   {false, true, 2305, 1152, 384},
      {false, true, 2305, 384, 384},    {false, true, 2305, 1536, 384}, {false, true, 2305, 384, 1536}};
  for (const Shape& s : gemm_shapes) {
    if (g_only && &s != &gemm_shapes[0]) break;
    const double eigen = sgemm_gflops(GemmF32Kernel::eigen, s.ta, s.tb, s.M, s.N, s.K);
    const double ours = sgemm_gflops(GemmF32Kernel::avx512, s.ta, s.tb, s.M, s.N, s.K);
    std::printf("| %lld x %lld x %lld | %c%c | %.1f | %.1f | %.0f%% | %s |\n", static_cast<long long>(s.M),
                static_cast<long long>(s.N), static_cast<long long>(s.K), s.ta ? 'T' : 'N', s.tb ? 'T' : 'N', eigen,
                ours, 100.0 * ours / (210.0 * threads), gemm_f32_kernel_name(s.ta, s.tb, s.M, s.N, s.K));
  }
  if (g_gemm_only) return;
  // ---- conv2d --------------------------------------------------------------
  std::printf(
      "\n| conv2d (%d thr) | batch | fwd ms/img | fwd GFLOP/s | fwd %% sgemm | bwd ms/img | bwd GFLOP/s | bwd %% sgemm |\n"
      "|---|---:|---:|---:|---:|---:|---:|---:|\n",
      threads);
  const SgemmRef ref;
  char b1[16], b2[16];
  if (g_only && std::none_of(std::begin(kCases), std::end(kCases),
                             [](const ConvCase& c) { return std::strstr(c.name, g_only) != nullptr; }))
    std::printf("| (no conv layer name contains \"%s\") | | | | | | | |\n", g_only);
  for (int64_t N : {1, 4}) {
    double ff = 0, ft = 0, bf = 0, bt = 0, ffb = 0, ftb = 0;  // totals (and without the stem)
    std::vector<double> refs;
    for (const ConvCase& c : kCases) {
      if (g_only && !std::strstr(c.name, g_only)) continue;
      const ConvTiming t = time_conv(ref, c, N);
      const double fg = t.fwd_flops / t.fwd.s / 1e9, bg = t.bwd_flops / t.bwd.s / 1e9;
      std::printf("| %s | %lld | %.2f | %.1f | %s | %.2f | %.1f | %s |\n", c.name, static_cast<long long>(N),
                  1e3 * t.fwd.s / N, fg, pct(t.fwd.ratio, b1), 1e3 * t.bwd.s / N, bg, pct(t.bwd.ratio, b2));
      ff += t.fwd_flops;
      ft += t.fwd.s;
      bf += t.bwd_flops;
      bt += t.bwd.s;
      if (c.input_grad) {
        ffb += t.fwd_flops;
        ftb += t.fwd.s;
      }
      refs.push_back(t.fwd.ref);
      refs.push_back(t.bwd.ref);
    }
    if (g_only) continue;  // the aggregates are over the whole layer list
    // Aggregates against the median of all the paired sgemm references.
    const double r = median(refs);
    std::printf("| **aggregate, all layers** | %lld | %.2f | **%.1f** | **%s** | %.2f | **%.1f** | **%s** |\n",
                static_cast<long long>(N), 1e3 * ft / N, ff / ft / 1e9, pct(ff / ft / 1e9 / r, b1), 1e3 * bt / N,
                bf / bt / 1e9, pct(bf / bt / 1e9 / r, b2));
    std::printf("| aggregate fwd without the stem | %lld | %.2f | %.1f | %s | | | |\n", static_cast<long long>(N),
                1e3 * ftb / N, ffb / ftb / 1e9, pct(ffb / ftb / 1e9 / r, b1));
    std::printf("| (paired sgemm 1024^3 reference, median) | %lld | | %.1f | 100%% | | | |\n",
                static_cast<long long>(N), r);
  }
}

}  // namespace

int main(int argc, char** argv) {
  int only_threads = 0;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) {
      g_runs = 2;
    } else if (std::strcmp(argv[i], "--gemm") == 0) {
      g_gemm_only = true;
    } else if (std::strcmp(argv[i], "--only") == 0 && i + 1 < argc) {
      g_only = argv[++i];
    } else if (std::strcmp(argv[i], "--threads") == 0 && i + 1 < argc) {
      char* end = nullptr;
      const long n = std::strtol(argv[++i], &end, 10);
      if (*argv[i] == '\0' || *end != '\0' || n < 1 || n > 1024) {
        std::fprintf(stderr, "bench_core: --threads expects a positive integer, got '%s'\n", argv[i]);
        return 2;
      }
      only_threads = static_cast<int>(n);
    } else {
      std::fprintf(stderr, "usage: bench_core [--quick] [--gemm] [--only SUBSTR] [--threads N]\n");
      return 2;
    }
  }
  std::printf("# bench_core\n\nGEMM backend: %s. float32, median of %d timed runs after a warm-up.\n",
              gemm_backend_name(), g_runs);
  std::printf("Wall clock. Load average at start: %s\n", load_average().c_str());
  std::printf("conv FLOPs = 2*N*OC*C*KH*KW*OH*OW (fwd); bwd = dx + dW = 2x fwd (stem: dW only, 1x).\n");
  std::printf("%% sgemm: median over runs of conv GFLOP/s / sgemm 1024^3 GFLOP/s timed just before it.\n");
  const double t0 = now_s();
  if (only_threads > 0) {
    run_threads(only_threads);
  } else {
    for (int threads : {2, 1}) run_threads(threads);
  }
  std::printf("\n(total bench time %.1f s; load average at end: %s)\n", now_s() - t0, load_average().c_str());
  return 0;
}
