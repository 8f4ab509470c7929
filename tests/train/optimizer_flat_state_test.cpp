// The optimizer's slots over flat buffers: one allocation per slot kind,
// mixed dtypes side by side, state() listing only the slots used (sorted),
// load_state converting dtypes, keeping unknown slots, resetting the slots it
// does not hold and changing nothing when it refuses, and a step refusing
// parameter lists changed afterwards.
#include <gtest/gtest.h>

#include <memory>
#include <stdexcept>

#include "core/kernels/parallel.h"
#include "core/random.h"
#include "tests/support/error_message.h"
#include "train/optimizer.h"

namespace auxft::train {
namespace {

std::vector<std::string> keys(const std::vector<std::pair<std::string, Tensor>>& state) {
  std::vector<std::string> out;
  for (const auto& [k, t] : state) out.push_back(k);
  return out;
}

Tensor param(std::vector<double> v, DType dt = DType::f64) {
  const int64_t n = static_cast<int64_t>(v.size());
  return Tensor::from_vector(v, {n}, dt).requires_grad_();
}

TEST(OptimizerFlatState, SlotsOfOneKindShareOneAllocation) {
  Tensor a = param({1, 2, 3}), b = param({4, 5}), c = param({6});
  Adam opt({{"decay", {a, b}, 1e-2, 0.0, 1e-2, 0.0}, {"bias", {c}, 1e-2, 0.0, 1e-2, 0.0}});
  for (Tensor* p : {&a, &b, &c}) p->set_grad(Tensor::ones(p->shape(), DType::f64));
  opt.step();
  auto st = opt.state();
  ASSERT_EQ(keys(st), (std::vector<std::string>{"bias.0.exp_avg", "bias.0.exp_avg_sq", "decay.0.exp_avg",
                                                "decay.0.exp_avg_sq", "decay.1.exp_avg", "decay.1.exp_avg_sq",
                                                "steps"}));
  const auto& m_bias = st[0].second.impl(), &m_a = st[2].second.impl(), &m_b = st[4].second.impl();
  EXPECT_EQ(m_a.storage, m_b.storage);
  EXPECT_EQ(m_a.storage, m_bias.storage);
  EXPECT_NE(m_a.storage, st[3].second.impl().storage);  // exp_avg_sq: its own buffer
  EXPECT_EQ(m_a.offset, 0);
  EXPECT_EQ(m_b.offset, 8);     // 3 doubles rounded up to 64 bytes
  EXPECT_EQ(m_bias.offset, 16);
  // m after one step of gradient 1: (1 - beta1) * 1.
  EXPECT_EQ(st[4].second.to_vector(), (std::vector<double>{1 - 0.937, 1 - 0.937}));
}

TEST(OptimizerFlatState, MixedDtypesStepAsTheyDoAlone) {
  const std::vector<double> va{0.5, -1.5, 2.0}, vb{3.0, -0.25};
  Tensor a = param(va, DType::f32), b = param(vb, DType::f64);
  Tensor a1 = param(va, DType::f32), b1 = param(vb, DType::f64);
  Adam both({{"g", {a, b}, 1e-2, 1e-3, 1e-2, 1e-3}});
  Adam only_a({{"g", {a1}, 1e-2, 1e-3, 1e-2, 1e-3}}), only_b({{"g", {b1}, 1e-2, 1e-3, 1e-2, 1e-3}});
  for (int k = 0; k < 3; ++k) {
    const Tensor ga = Tensor::from_vector({0.1 * k, -0.2, 0.3}, {3}, DType::f32);
    const Tensor gb = Tensor::from_vector({-0.4, 0.05 * k}, {2}, DType::f64);
    a.set_grad(ga.clone());
    b.set_grad(gb.clone());
    a1.set_grad(ga.clone());
    b1.set_grad(gb.clone());
    both.step();
    only_a.step();
    only_b.step();
  }
  EXPECT_EQ(a.to_vector(), a1.to_vector());
  EXPECT_EQ(b.to_vector(), b1.to_vector());
  EXPECT_NE(a.to_vector(), va);
}

TEST(OptimizerFlatState, AStepSplitOverThreadsUpdatesEveryElementOnce) {
  // One parallel range over all parameters: thread blocks cross parameter
  // boundaries; each parameter must end as when stepped alone.
  const int threads_before = num_threads();
  set_num_threads(3);
  Generator gen(7);
  std::vector<Tensor> ps, alone;
  for (int64_t n : {10001, 7, 0, 30000}) {
    ps.push_back(Tensor::randn({n}, gen, DType::f32).requires_grad_());
    alone.push_back(ps.back().clone().requires_grad_());
  }
  Sgd all({{"a", {ps[0], ps[1]}, 1e-2, 1e-3, 1e-2, 1e-3}, {"b", {ps[2], ps[3]}, 2e-2, 0.0, 2e-2, 0.0}});
  std::vector<std::unique_ptr<Sgd>> each;
  for (size_t k = 0; k < alone.size(); ++k)
    each.push_back(std::make_unique<Sgd>(std::vector<ParamGroup>{
        {k < 2 ? "a" : "b", {alone[k]}, k < 2 ? 1e-2 : 2e-2, k < 2 ? 1e-3 : 0.0, 1e-2, 0.0}}));
  for (int step = 0; step < 2; ++step) {
    for (size_t k = 0; k < ps.size(); ++k) {
      const Tensor g = Tensor::randn(ps[k].shape(), gen, DType::f32);
      ps[k].set_grad(g.clone());
      alone[k].set_grad(g.clone());
      each[k]->step();
    }
    all.step();
  }
  set_num_threads(threads_before);
  for (size_t k = 0; k < ps.size(); ++k) EXPECT_EQ(ps[k].to_vector(), alone[k].to_vector()) << "parameter " << k;
}

TEST(OptimizerFlatState, ASkippedParameterHasNoSlots) {
  Tensor a = param({1, 2}), b = param({3});
  Sgd opt({{"g", {a, b}, 1e-1, 0.0, 1e-1, 0.0}}, SgdOptions{0.9, false});
  b.set_grad(Tensor::from_vector({2.0}, {1}, DType::f64));
  opt.step();
  auto st = opt.state();
  EXPECT_EQ(keys(st), (std::vector<std::string>{"g.1.momentum_buffer", "steps"}));
  EXPECT_EQ(st[0].second.item(), 2.0);
  EXPECT_EQ(a.to_vector(), (std::vector<double>{1, 2}));
  EXPECT_DOUBLE_EQ(b.item(), 3.0 - 0.1 * 2.0);
}

TEST(OptimizerFlatState, LoadConvertsDtypesAndKeepsUnknownSlots) {
  Tensor a = param({1, 2}, DType::f32);
  Adam opt({{"g", {a}, 1e-2, 0.0, 1e-2, 0.0}});
  opt.load_state({{"g.0.exp_avg", Tensor::from_vector({0.25, -0.5}, {2}, DType::f64)},
                  {"g.0.legacy", Tensor::from_vector({7, 8}, {2}, DType::f64)},
                  {"steps", Tensor::scalar(4.0, DType::f64)}});
  EXPECT_EQ(opt.steps_taken(), 4);
  auto st = opt.state();
  ASSERT_EQ(keys(st), (std::vector<std::string>{"g.0.exp_avg", "g.0.legacy", "steps"}));
  EXPECT_EQ(st[0].second.dtype(), DType::f32);
  EXPECT_EQ(st[0].second.to_vector(), (std::vector<double>{0.25, -0.5}));
  EXPECT_EQ(st[1].second.to_vector(), (std::vector<double>{7, 8}));
}

TEST(OptimizerFlatState, ALoadForgetsTheSlotsItDoesNotHold) {
  Tensor a = param({1, 2}), fresh = param({1, 2});
  Adam used({{"g", {a}, 1e-2, 0.0, 1e-2, 0.0}}), unused({{"g", {fresh}, 1e-2, 0.0, 1e-2, 0.0}});
  a.set_grad(Tensor::from_vector({3, -4}, {2}, DType::f64));
  used.step();  // exp_avg_sq is no longer zero
  const std::vector<std::pair<std::string, Tensor>> st{{"g.0.exp_avg", Tensor::from_vector({0.5, 0.5}, {2}, DType::f64)},
                                                       {"steps", Tensor::scalar(2.0, DType::f64)}};
  used.load_state(st);
  unused.load_state(st);
  EXPECT_EQ(keys(used.state()), (std::vector<std::string>{"g.0.exp_avg", "steps"}));
  a.copy_(fresh);
  const Tensor g = Tensor::from_vector({0.1, 0.2}, {2}, DType::f64);
  a.set_grad(g.clone());
  fresh.set_grad(g.clone());
  used.step();
  unused.step();
  EXPECT_EQ(a.to_vector(), fresh.to_vector());
}

TEST(OptimizerFlatState, ARefusedLoadChangesNothing) {
  Tensor a = param({1, 2});
  Adam opt({{"g", {a}, 1e-2, 0.0, 1e-2, 0.0}});
  a.set_grad(Tensor::from_vector({1, 1}, {2}, DType::f64));
  opt.step();
  const std::vector<double> m = opt.state()[0].second.to_vector();
  const std::string err = testing::error_message<std::invalid_argument>([&] {
    opt.load_state({{"g.0.exp_avg", Tensor::zeros({2}, DType::f64)},
                    {"g.1.exp_avg", Tensor::zeros({2}, DType::f64)},
                    {"steps", Tensor::scalar(9.0, DType::f64)}});
  });
  EXPECT_EQ(err, "optimizer state: entry 'g.1.exp_avg' [2] matches no parameter");
  EXPECT_EQ(opt.steps_taken(), 1);
  EXPECT_EQ(opt.state()[0].second.to_vector(), m);
  EXPECT_EQ(testing::error_message<std::invalid_argument>([&] { opt.load_state({}); }),
            "optimizer state: missing 'steps'");
}

TEST(OptimizerFlatState, AStepRefusesParametersAddedAfterConstruction) {
  Tensor a = param({1, 2}), b = param({3});
  Adam opt({{"g", {a}, 1e-2, 0.0, 1e-2, 0.0}});
  opt.groups()[0].params.push_back(b);
  EXPECT_EQ(testing::error_message<std::logic_error>([&] { opt.step(); }),
            "optimizer: the parameter groups changed after the optimizer was made");
}

}  // namespace
}  // namespace auxft::train
