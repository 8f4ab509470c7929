// Training-step benchmark: ms/image of one step (zero_grad, train-mode
// forward, loss, backward, Adam step) of YOLOv8n (31 classes) with and
// without the 3x3 AuXFT Translator, at 672 batch 4 and 320 batch 16, next to
// our own PyTorch model (bench/ref/train_step_ref.py) measured in the same
// run with the same threads (torch.set_num_threads, OPENBLAS_NUM_THREADS,
// tcmalloc preloaded when present), and the peak resident memory of each
// side (every case runs in a fresh process).
//
// loss = sum of the three head maps' means [+ sum_i MSE + L1 (R_i, O)] with a
// fixed random oracle target O on the grid (48 at 672, 23 at 320). The
// detection loss and its assigner are left out on both sides (plain-C++
// bookkeeping, not the network; see bench/bench_yolo for the forward alone).
//
//   build/bench/bench_train [--threads 2] [--iters 3] [--no-torch]
#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "core/kernels/parallel.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "train/optimizer.h"

using namespace auxft;

namespace {

struct Case {
  int imgsz, batch, grid;
  bool translator;
};

double json_number(const std::string& s, const char* key) {
  const std::string k = std::string("\"") + key + "\":";
  const size_t p = s.find(k);
  return p == std::string::npos ? -1.0 : std::atof(s.c_str() + p + k.size());
}

std::string run(const std::string& cmd) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  if (pclose(p) != 0) std::fprintf(stderr, "failed: %s\n%s", cmd.c_str(), out.c_str());
  return out;
}

// One case in this process; prints {"ms_per_image": .., "peak_rss_mb": ..}.
int run_one(const Case& c, int threads, int iters) {
  set_num_threads(threads);
  nn::YoloV8Options yo;
  yo.nc = 31;
  auto model = std::make_shared<nn::YoloV8>(yo);
  std::shared_ptr<nn::Translator> tr;
  Generator gen(0);
  if (c.translator) tr = std::make_shared<nn::Translator>(nn::TranslatorConfig{}, &gen);
  std::vector<Tensor> params;
  for (auto& [n, p] : model->named_parameters(true)) params.push_back(p);
  if (tr)
    for (auto& [n, p] : tr->named_parameters(true)) params.push_back(p);
  train::Adam opt({{"all", params, 1e-3, 1e-4, 1e-3, 1e-4}});
  model->train();
  const Tensor x = Tensor::rand({c.batch, 3, c.imgsz, c.imgsz}, gen);
  const Tensor target = Tensor::randn({c.batch, 384, c.grid, c.grid}, gen);
  auto step = [&] {
    opt.zero_grad();
    nn::YoloV8Output out = model->forward(x);
    Tensor loss = mean(out.maps[0]);
    for (size_t i = 1; i < out.maps.size(); ++i) loss = add(loss, mean(out.maps[i]));
    if (tr)
      for (const Tensor& r : tr->forward(out.feats, {c.grid, c.grid}))
        loss = add(loss, add(mse_loss(r, target), l1_loss(r, target)));
    loss.backward();
    opt.step();
  };
  step();  // warm-up
  std::vector<double> ms;
  for (int i = 0; i < iters; ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    step();
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  std::printf("{\"ms_per_image\": %.3f, \"peak_rss_mb\": %.1f}\n", ms[ms.size() / 2] / c.batch, ru.ru_maxrss / 1024.0);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  // As apps/main.cpp: without a choice, re-run with the passive OpenMP wait policy.
  if (!std::getenv("OMP_WAIT_POLICY")) {
    setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    execv("/proc/self/exe", argv);
  }
  int threads = 2, iters = 3;
  bool torch = true;
  int one = -1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--threads" && i + 1 < argc) threads = std::atoi(argv[++i]);
    else if (a == "--iters" && i + 1 < argc) iters = std::atoi(argv[++i]);
    else if (a == "--no-torch") torch = false;
    else if (a == "--one" && i + 1 < argc) one = std::atoi(argv[++i]);
    else {
      std::printf("usage: bench_train [--threads 2] [--iters 3] [--no-torch]\n");
      return a == "--help" || a == "-h" ? 0 : 2;
    }
  }
  const std::vector<Case> cases = {{672, 4, 48, false}, {672, 4, 48, true}, {320, 16, 23, false}, {320, 16, 23, true}};
  if (one >= 0) return run_one(cases.at(one), threads, iters);
  const std::string self = std::filesystem::read_symlink("/proc/self/exe").string();
  std::string env = "OPENBLAS_NUM_THREADS=" + std::to_string(threads) + " OMP_NUM_THREADS=" + std::to_string(threads);
  const char* tcmalloc = "/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4";
  const std::string torch_env = env + (std::filesystem::exists(tcmalloc) ? std::string(" LD_PRELOAD=") + tcmalloc : "");
  std::printf("training step, YOLOv8n nc=31, %d threads, median of %d steps (ms/image; peak RSS MiB)\n", threads, iters);
  std::printf("%-22s %10s %10s %8s %10s %10s\n", "case", "ours", "torch", "ratio", "ours RSS", "torch RSS");
  for (size_t i = 0; i < cases.size(); ++i) {
    const Case& c = cases[i];
    const std::string ours = run(env + " " + self + " --one " + std::to_string(i) + " --threads " + std::to_string(threads) +
                                 " --iters " + std::to_string(iters));
    std::string ref;
    if (torch)
      ref = run(torch_env + " /usr/bin/python3 " AUXFT_SOURCE_DIR "/bench/ref/train_step_ref.py --threads " +
                std::to_string(threads) + " --imgsz " + std::to_string(c.imgsz) + " --batch " + std::to_string(c.batch) +
                " --grid " + std::to_string(c.grid) + " --iters " + std::to_string(iters) + (c.translator ? " --translator" : ""));
    const double a = json_number(ours, "ms_per_image"), b = torch ? json_number(ref, "ms_per_image") : -1;
    char name[64];
    std::snprintf(name, sizeof name, "%d b%d %s", c.imgsz, c.batch, c.translator ? "+translator" : "detector");
    std::printf("%-22s %10.1f %10.1f %7.2fx %10.0f %10.0f\n", name, a, b, b > 0 ? a / b : 0.0,
                json_number(ours, "peak_rss_mb"), torch ? json_number(ref, "peak_rss_mb") : -1.0);
    std::fflush(stdout);
  }
  return 0;
}
