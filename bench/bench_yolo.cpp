// bench_yolo: YOLOv8 speed of our engine next to PyTorch, measured in the same run.
//
// Prints, for 1 and 2 threads:
//   - eval-mode forward ms/image at 640x640, batch 1, under no-grad;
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
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <unistd.h>

#include "core/autograd/grad_mode.h"
#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "nn/yolo/yolov8.h"

namespace {
using namespace auxft;

double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }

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
  double eval_ms = -1, train_ms = -1;  // per image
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

// Parses `"key": value` out of the script's one-line JSON.
double json_number(const std::string& s, const char* key) {
  const std::string k = std::string("\"") + key + "\":";
  const size_t p = s.find(k);
  return p == std::string::npos ? -1.0 : std::atof(s.c_str() + p + k.size());
}

Times bench_torch(const std::string& python, char scale, int threads, int iters, int train_iters) {
  std::string env = "OPENBLAS_NUM_THREADS=" + std::to_string(threads) + " OMP_NUM_THREADS=" + std::to_string(threads);
  const char* tcmalloc = "/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4";
  if (std::filesystem::exists(tcmalloc)) env += std::string(" LD_PRELOAD=") + tcmalloc;
  const std::string cmd = env + " " + python + " " AUXFT_SOURCE_DIR "/tests/nn/ref/yolov8_ref.py bench --scale " +
                          std::string(1, scale) + " --threads " + std::to_string(threads) + " --iters " +
                          std::to_string(iters) + " --train-iters " + std::to_string(train_iters) + " 2>&1";
  Times t;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return t;
  std::string out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  if (pclose(p) != 0) {
    std::fprintf(stderr, "torch reference failed: %s\n%s", cmd.c_str(), out.c_str());
    return t;
  }
  t.eval_ms = json_number(out, "eval_ms");
  t.train_ms = json_number(out, "train_ms_per_image");
  return t;
}

std::string fmt(double ms) {
  char b[32];
  if (ms < 0) return "-";
  std::snprintf(b, sizeof b, "%.1f", ms);
  return b;
}
std::string ratio(double a, double b) {
  char r[32];
  if (a < 0 || b <= 0) return "-";
  std::snprintf(r, sizeof r, "%.2fx", a / b);
  return r;
}

}  // namespace

int main(int argc, char** argv) {
  // libgomp reads OMP_WAIT_POLICY before main; its default spins idle threads,
  // which on a shared 2-core machine makes 2-thread timings meaningless (for
  // torch too, which inherits the variable). Unless the user chose, re-run
  // ourselves with PASSIVE, as apps/main.cpp does.
  if (!std::getenv("OMP_WAIT_POLICY")) {
    setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    execv("/proc/self/exe", argv);  // returns only on failure: then carry on
  }
  char scale = 'n';
  int iters = 5, train_iters = 3;
  bool torch = true;
  std::vector<int> threads = {1, 2};
  std::string python = std::filesystem::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bench_yolo: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--scale") scale = next()[0];
    else if (a == "--iters") iters = std::atoi(next().c_str());
    else if (a == "--train-iters") train_iters = std::atoi(next().c_str());
    else if (a == "--no-torch") torch = false;
    else if (a == "--python") python = next();
    else if (a == "--quick") iters = 1, train_iters = 1;
    else if (a == "--threads") {
      threads.clear();
      const std::string s = next();
      for (size_t p = 0; p < s.size();) {
        threads.push_back(std::atoi(s.c_str() + p));
        const size_t c = s.find(',', p);
        p = c == std::string::npos ? s.size() : c + 1;
      }
    } else {
      std::printf("usage: bench_yolo [--scale n] [--iters 5] [--train-iters 3] [--threads 1,2] [--no-torch] "
                  "[--python PATH] [--quick]\n");
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }
  std::printf("OMP_WAIT_POLICY=%s\n", std::getenv("OMP_WAIT_POLICY") ? std::getenv("OMP_WAIT_POLICY") : "(default)");
  std::printf("YOLOv8%c nc=80; eval: forward ms/image at 640, batch 1; train: forward+backward ms/image at 672, "
              "batch 4; median of %d / %d runs\n",
              scale, iters, train_iters);
  std::printf("%-8s %12s %12s %8s   %12s %12s %8s\n", "threads", "eval ours", "eval torch", "ratio", "train ours",
              "train torch", "ratio");
  for (int t : threads) {
    const Times ours = bench_ours(scale, t, iters, train_iters);
    const Times ref = torch ? bench_torch(python, scale, t, iters, train_iters) : Times{};
    std::printf("%-8d %12s %12s %8s   %12s %12s %8s\n", t, fmt(ours.eval_ms).c_str(), fmt(ref.eval_ms).c_str(),
                ratio(ours.eval_ms, ref.eval_ms).c_str(), fmt(ours.train_ms).c_str(), fmt(ref.train_ms).c_str(),
                ratio(ours.train_ms, ref.train_ms).c_str());
    std::fflush(stdout);
  }
  return 0;
}
