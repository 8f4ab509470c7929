// `auxft demo`: fits a tiny conv net (Conv-BN-SiLU-Conv) to the outputs of a
// fixed random teacher net with plain gradient descent, to show the engine
// end to end on a fresh machine (no data, no weights needed).
#include <chrono>
#include <cstdio>

#include "apps/cli_limits.h"
#include "apps/command.h"
#include "core/autograd/grad_mode.h"
#include "core/ops/ops.h"
#include "core/random.h"

namespace auxft::apps {
namespace {

struct DemoOptions {
  int steps = 60;
  int64_t size = 32;
  int64_t batch = 4;
  double lr = 0.05;
  uint64_t seed = 0;
};

struct TinyNet {
  Tensor w1, gamma, beta, mean, var, w2, b2;
  explicit TinyNet(Generator& g, bool trainable) {
    w1 = Tensor::randn({8, 3, 3, 3}, g) * 0.3;
    gamma = Tensor::ones({8});
    beta = Tensor::zeros({8});
    mean = Tensor::zeros({8});
    var = Tensor::ones({8});
    w2 = Tensor::randn({2, 8, 3, 3}, g) * 0.2;
    b2 = Tensor::zeros({2});
    if (trainable)
      for (Tensor* p : params()) p->requires_grad_();
  }
  std::vector<Tensor*> params() { return {&w1, &gamma, &beta, &w2, &b2}; }
  Tensor forward(const Tensor& x, bool training) {
    Tensor h = conv2d(x, w1, Tensor(), {{2, 2}, {1, 1}});
    h = silu(batch_norm2d(h, gamma, beta, mean, var, training, 0.03, 1e-3));
    return conv2d(h, w2, b2, {{1, 1}, {1, 1}});
  }
};

void run_demo(const DemoOptions& opt) {
  Generator gen(opt.seed);
  TinyNet teacher(gen, false), student(gen, true);
  Tensor x = Tensor::rand({opt.batch, 3, opt.size, opt.size}, gen);
  Tensor target;
  {
    NoGradGuard no_grad;
    target = teacher.forward(x, true);
  }
  std::printf("demo: fitting a Conv-BN-SiLU-Conv student to a random teacher on %lld images of %lldx%lld\n",
              static_cast<long long>(opt.batch), static_cast<long long>(opt.size), static_cast<long long>(opt.size));
  const auto t0 = std::chrono::steady_clock::now();
  double first = 0, last = 0;
  for (int step = 0; step < opt.steps; ++step) {
    for (Tensor* p : student.params()) p->zero_grad();
    Tensor loss = mse_loss(student.forward(x, true), target);
    loss.backward();
    for (Tensor* p : student.params()) {
      NoGradGuard no_grad;
      p->copy_(sub(*p, p->grad() * opt.lr));
    }
    last = loss.item();
    if (step == 0) first = last;
    if (step % 10 == 0 || step + 1 == opt.steps) std::printf("  step %3d  mse %.6f\n", step, last);
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("demo: mse %.6f -> %.6f in %d steps (%.2f s)\n", first, last, opt.steps, secs);
  if (!(last < first)) throw std::runtime_error("demo: the loss did not fall");
}

void setup(CLI::App& root) {
  auto opt = std::make_shared<DemoOptions>();
  CLI::App* cmd = root.add_subcommand("demo", "Fit a tiny conv net with the engine (no data needed)");
  cmd->add_option("--steps", opt->steps, "gradient steps")->capture_default_str()->check(IntRange(1, 1000000));
  cmd->add_option("--size", opt->size, "image side")->capture_default_str()->check(IntRange(8, 1024));
  cmd->add_option("--batch", opt->batch, "images")->capture_default_str()->check(IntRange(1, 256));
  cmd->add_option("--lr", opt->lr, "learning rate")->capture_default_str()->check(RealRange(0, 100));
  cmd->add_option("--seed", opt->seed, "random seed")->capture_default_str();
  cmd->callback([opt] { run_demo(*opt); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(demo, setup);

}  // namespace auxft::apps
