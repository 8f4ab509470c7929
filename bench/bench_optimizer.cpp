// bench_optimizer: the per-step cost of the optimizer update and of the EMA
// on YOLOv8n's parameters (80 classes, ~3.2M parameters in ~200 tensors),
// grouped as the trainer groups them (conv weights with decay, BN weights,
// biases). Times Adam, AdamW and SGD step() with random gradients, then
// ModelEma::update and BlendEma::update (every step) on the state dict.
// Each number is the median of the timed runs, after two warm-up runs; each
// line ends with an FNV-1a hash of the parameters and state after them, for
// comparing two builds bit for bit (the same runs give the same hashes).
//   build/bench/bench_optimizer [--threads 1] [--runs 30]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/kernels/parallel.h"
#include "core/random.h"
#include "nn/yolo/yolov8.h"
#include "train/ema.h"
#include "train/optimizer.h"

using namespace auxft;

namespace {

double median_ms(int runs, const std::function<void()>& f) {
  f();
  f();
  std::vector<double> ms;
  for (int r = 0; r < runs; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    f();
    ms.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(ms.begin(), ms.end());
  return ms[ms.size() / 2];
}

// The trainer's three groups: weights (decay), BN weights and biases (no decay).
std::vector<train::ParamGroup> yolo_groups(const nn::YoloV8& model) {
  std::vector<train::ParamGroup> g(3);
  g[0] = {"weights", {}, 1e-3, 5e-4, 1e-3, 5e-4};
  g[1] = {"bn", {}, 1e-3, 0.0, 1e-3, 0.0};
  g[2] = {"bias", {}, 1e-3, 0.0, 1e-3, 0.0};
  for (auto& [name, p] : model.named_parameters(true)) {
    const bool bias = name.size() >= 5 && name.compare(name.size() - 5, 5, ".bias") == 0;
    g[bias ? 2 : p.dim() > 1 ? 0 : 1].params.push_back(p);
  }
  return g;
}

void set_random_grads(const std::vector<train::ParamGroup>& groups, Generator& gen) {
  for (const auto& g : groups)
    for (const Tensor& p : g.params) {
      Tensor grad = Tensor::randn(p.shape(), gen, p.dtype());
      const_cast<Tensor&>(p).set_grad(grad);
    }
}

// FNV-1a over the bytes of each tensor (contiguous ones: parameters, slots, shadows).
uint64_t hash_tensors(const std::vector<Tensor>& ts) {
  uint64_t h = 1469598103934665603ull;
  for (const Tensor& t : ts) {
    const auto* b = static_cast<const unsigned char*>(t.raw_data());
    const size_t n = static_cast<size_t>(t.numel()) * dtype_size(t.dtype());
    for (size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  }
  return h;
}

std::vector<Tensor> values(const std::vector<std::pair<std::string, Tensor>>& named) {
  std::vector<Tensor> out;
  for (const auto& [k, t] : named) out.push_back(t);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  int threads = 1, runs = 30;
  for (int i = 1; i + 1 < argc; ++i) {
    if (!std::strcmp(argv[i], "--threads")) threads = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--runs")) runs = std::atoi(argv[++i]);
  }
  set_num_threads(threads);
  nn::YoloV8Options yo;
  yo.nc = 80;
  auto model = std::make_shared<nn::YoloV8>(yo);
  auto groups = yolo_groups(*model);
  int64_t n = 0, tensors = 0;
  for (const auto& g : groups)
    for (const Tensor& p : g.params) n += p.numel(), ++tensors;
  std::printf("yolov8n (nc 80): %lld parameters in %lld tensors, %d thread(s), median of %d runs\n",
              static_cast<long long>(n), static_cast<long long>(tensors), threads, runs);
  Generator gen(0);
  set_random_grads(groups, gen);
  auto bench_opt = [&](const char* label, std::unique_ptr<train::Optimizer> opt) {
    const double ms = median_ms(runs, [&] { opt->step(); });
    std::vector<Tensor> ts = values(opt->state());
    for (const auto& g : opt->groups()) ts.insert(ts.end(), g.params.begin(), g.params.end());
    std::printf("  %-26s %8.3f ms/step  hash %016llx\n", label, ms, static_cast<unsigned long long>(hash_tensors(ts)));
  };
  bench_opt("Adam step", std::make_unique<train::Adam>(groups, train::AdamOptions{0.937, 0.999, 1e-8, false}));
  bench_opt("AdamW step", std::make_unique<train::Adam>(groups, train::AdamOptions{0.937, 0.999, 1e-8, true}));
  bench_opt("SGD (nesterov) step", std::make_unique<train::Sgd>(groups, train::SgdOptions{0.937, true}));
  const train::NamedTensors live = model->state_dict();
  train::ModelEma model_ema(live);
  const double model_ms = median_ms(runs, [&] { model_ema.update(live); });
  std::printf("  %-26s %8.3f ms/step  hash %016llx\n", "ModelEma update", model_ms,
              static_cast<unsigned long long>(hash_tensors(values(model_ema.shadow()))));
  train::BlendEma blend_ema(live, 0.6, 1);
  int64_t step = 0;
  const double blend_ms = median_ms(runs, [&] { blend_ema.update(live, ++step); });
  std::printf("  %-26s %8.3f ms/step  hash %016llx\n", "BlendEma update (every 1)", blend_ms,
              static_cast<unsigned long long>(hash_tensors(values(blend_ema.shadow()))));
  return 0;
}
