// Optimizers and the warmup-cosine schedule vs torch.optim (tests/train/ref/optim_ref.py),
// EMA rules and gradient clipping on hand-computed values.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "core/npy.h"
#include "tests/support/reference.h"
#include "core/ops/ops.h"
#include "train/ema.h"
#include "train/optimizer.h"
#include "train/schedule.h"

namespace auxft::train {
namespace {

const std::string& ref_dir() {
  static const std::string dir = testing::reference_dir("tests/train/ref/optim_ref.py");
  return dir;
}

void run_and_compare(const std::string& kind) {
  const std::string d = ref_dir();
  Tensor a = load_npy(d + "/p0.npy").requires_grad_(), b = load_npy(d + "/p1.npy").requires_grad_();
  Tensor ga = load_npy(d + "/g0.npy"), gb = load_npy(d + "/g1.npy");
  std::vector<ParamGroup> groups{{"decay", {a}, 1e-2, 1e-2, 1e-2, 1e-2}, {"no_decay", {b}, 2e-2, 0.0, 2e-2, 0.0}};
  std::unique_ptr<Optimizer> opt;
  if (kind == "sgd") opt = std::make_unique<Sgd>(groups, SgdOptions{0.9, true});
  else opt = std::make_unique<Adam>(groups, AdamOptions{0.937, 0.999, 1e-8, kind == "adamw"});
  WarmupCosine sched{3, 6, 1e-6};
  for (int64_t k = 0; k < ga.size(0); ++k) {
    sched.apply(*opt, k);
    a.set_grad(reshape(narrow(ga, 0, k, 1), a.shape()).contiguous_copy());
    b.set_grad(reshape(narrow(gb, 0, k, 1), b.shape()).contiguous_copy());
    opt->step();
  }
  for (auto [t, name] : {std::pair{a, "p0"}, std::pair{b, "p1"}}) {
    auto got = t.to_vector(), want = load_npy(d + "/" + kind + "_" + name + ".npy").to_vector();
    for (size_t i = 0; i < want.size(); ++i) EXPECT_NEAR(got[i], want[i], 1e-12 * (1 + std::abs(want[i]))) << kind << " " << name << "[" << i << "]";
  }
}

TEST(Optimizer, adam_l2_matches_torch) { run_and_compare("adam"); }
TEST(Optimizer, adamw_matches_torch) { run_and_compare("adamw"); }
TEST(Optimizer, sgd_nesterov_matches_torch) { run_and_compare("sgd"); }

TEST(Schedule, warmup_cosine_factors_match_reference) {
  auto want = load_npy(ref_dir() + "/factors.npy").to_vector();
  WarmupCosine s{3, 6, 1e-6};
  for (size_t k = 0; k < want.size(); ++k) EXPECT_NEAR(s.factor(static_cast<int64_t>(k)), want[k], 1e-15);
  // The reference recipe: starts at lr0 * 1e-6, peaks near the end of warm-up.
  WarmupCosine ref{1000, 50000, 1e-6};
  EXPECT_NEAR(ref.factor(0), 1e-6, 1e-18);
  EXPECT_NEAR(ref.factor(1000), 0.5 * (1 + std::cos(M_PI * 1000 / 50000)), 1e-15);
}

TEST(Optimizer, state_round_trip_resumes_identically) {
  auto make = [](Tensor& p) {
    return std::make_unique<Adam>(std::vector<ParamGroup>{{"g", {p}, 1e-2, 1e-3, 1e-2, 1e-3}});
  };
  Tensor p1 = Tensor::from_vector({1, 2, 3}, {3}, DType::f64).requires_grad_();
  Tensor p2 = p1.clone().requires_grad_();
  auto o1 = make(p1), o2 = make(p2);
  Tensor g = Tensor::from_vector({0.1, -0.2, 0.3}, {3}, DType::f64);
  for (int i = 0; i < 3; ++i) { p1.set_grad(g.clone()); o1->step(); }
  p2.copy_(p1);
  auto o3 = make(p2);
  o3->load_state(o1->state());
  p1.set_grad(g.clone()); o1->step();
  p2.set_grad(g.clone()); o3->step();
  EXPECT_EQ(p1.to_vector(), p2.to_vector());
  auto bad = o1->state();
  bad[0].second = Tensor::zeros({4}, DType::f64);
  EXPECT_THROW(o3->load_state(bad), std::invalid_argument);
}

TEST(ClipGradNorm, scales_to_max_norm) {
  Tensor a = Tensor::zeros({2}, DType::f64).requires_grad_(), b = Tensor::zeros({1}, DType::f64).requires_grad_();
  a.set_grad(Tensor::from_vector({3, 0}, {2}, DType::f64));
  b.set_grad(Tensor::from_vector({4}, {1}, DType::f64));
  EXPECT_DOUBLE_EQ(clip_grad_norm({a, b}, 1.0), 5.0);
  EXPECT_NEAR(a.grad().at({0}), 3.0 / (5.0 + 1e-6), 1e-15);
  EXPECT_NEAR(b.grad().at({0}), 4.0 / (5.0 + 1e-6), 1e-15);
  EXPECT_NEAR(clip_grad_norm({a, b}, 10.0), 5.0 / (5.0 + 1e-6), 1e-12);  // below max: unchanged
  EXPECT_NEAR(a.grad().at({0}), 3.0 / (5.0 + 1e-6), 1e-15);
}

TEST(Ema, blend_every_n_steps_skips_free_tensors_and_loads_back) {
  Tensor w = Tensor::from_vector({1.0}, {1}, DType::f64), c = Tensor::from_vector({1.0}, {1}, DType::f64);
  NamedTensors live{{"model.0.conv.weight", w}, {"model.22.cv3.0.0.conv.weight", c}};
  BlendEma ema(live, 0.6, 10);
  w.fill_(2.0);
  c.fill_(5.0);
  ema.update(live, 9);  // not a multiple of 10: nothing happens
  EXPECT_EQ(w.item(), 2.0);
  ema.update(live, 10);
  EXPECT_NEAR(w.item(), 0.6 * 1.0 + 0.4 * 2.0, 1e-15);  // blended and written back
  EXPECT_EQ(c.item(), 5.0);                              // class branch trains freely
  EXPECT_EQ(ema.shadow()[1].second.item(), 5.0);
}

TEST(Ema, model_ema_decay_ramp) {
  Tensor w = Tensor::from_vector({0.0}, {1}, DType::f64);
  NamedTensors live{{"w", w}};
  ModelEma ema(live);
  w.fill_(1.0);
  ema.update(live);
  const double d = 0.9999 * (1 - std::exp(-1.0 / 2000.0));
  EXPECT_NEAR(ema.shadow()[0].second.item(), 1.0 - d, 1e-15);
  EXPECT_EQ(w.item(), 1.0);  // live model untouched
}

}  // namespace
}  // namespace auxft::train
