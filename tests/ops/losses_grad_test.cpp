// Gradient checks: l1_loss, mse_loss (gradients to pred and target),
// bce_with_logits, cross_entropy_soft (targets are constants), every
// reduction, permuted inputs; shape errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;
using testing::GradcheckResult;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("l1_loss");
AUXFT_GRADCHECK_COVERS("mse_loss");
AUXFT_GRADCHECK_COVERS("bce_with_logits");
AUXFT_GRADCHECK_COVERS("cross_entropy_soft");

using Worst = testing::WorstErrors;

const Reduction kReductions[] = {Reduction::none, Reduction::mean, Reduction::sum};
const std::vector<Shape> kShapes = {{5}, {2, 3}, {3, 1, 4}, {2, 3, 2, 2}, {1, 7}, {4, 3}, {2, 2, 3}, {3, 5}};

// target = pred + offset with |offset| in [0.05, 1]: |pred - target| stays
// far from l1's kink at 0 (>= 100x the finite-difference step).
Tensor target_near(const Tensor& pred, uint64_t seed) {
  std::vector<double> p = pred.to_vector();
  std::vector<double> off = rand_leaf(pred.shape(), seed + 500, 0.05, 1.0).to_vector();
  for (size_t i = 0; i < p.size(); ++i) p[i] += (i + seed) % 2 ? off[i] : -off[i];
  return Tensor::from_vector(p, pred.shape(), DType::f64);
}

using PairLoss = Tensor (*)(const Tensor&, const Tensor&, Reduction);

// Both pred and target are leaves: the target's gradient is checked too.
void check_pair_loss(const char* name, PairLoss op, bool permuted) {
  Worst w{name};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Shape& shape = kShapes[seed % kShapes.size()];
    const Reduction r = kReductions[seed % 3];
    Tensor p = rand_leaf(shape, seed);
    Tensor t = target_near(p, seed);
    auto f = [op, r, permuted](const std::vector<Tensor>& in) {
      if (!permuted) return op(in[0], in[1], r);
      // Same loss on transposed views of both: non-contiguous inputs.
      return op(transpose(in[0], 0, -1), transpose(in[1], 0, -1), r);
    };
    w.check(gradcheck1(name, f, {p, t}, seed));
  }
}

TEST(Gradcheck, l1_loss) { check_pair_loss("l1_loss", l1_loss, false); }
TEST(Gradcheck, mse_loss) { check_pair_loss("mse_loss", mse_loss, false); }
TEST(Gradcheck, l1_loss_permuted_input) { check_pair_loss("l1_loss(permuted)", l1_loss, true); }
TEST(Gradcheck, mse_loss_permuted_input) { check_pair_loss("mse_loss(permuted)", mse_loss, true); }

// Targets in [0, 1] (soft, as YOLOv8's IoU-weighted class targets), some exactly 0 or 1.
Tensor soft_target(const Shape& shape, uint64_t seed) {
  std::vector<double> t = rand_leaf(shape, seed + 300, 0.0, 1.0).to_vector();
  for (size_t i = 0; i < t.size(); i += 3) t[i] = (i / 3) % 2 ? 1.0 : 0.0;
  return Tensor::from_vector(t, shape, DType::f64);
}

TEST(Gradcheck, bce_with_logits) {
  Worst w{"bce_with_logits"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Shape& shape = kShapes[seed % kShapes.size()];
    const Reduction r = kReductions[seed % 3];
    Tensor x = rand_leaf(shape, seed);
    std::vector<double> v = x.to_vector();
    for (double& e : v) e *= 3.0;
    Tensor t = soft_target(shape, seed);
    w.check(gradcheck1("bce_with_logits", [r, t](const std::vector<Tensor>& in) { return bce_with_logits(in[0], t, r); },
                       {Tensor::from_vector(v, shape, DType::f64)}, seed));
  }
}

// Logits of magnitude 10..40 on both sides (the log1p(exp(-|x|)) branch).
TEST(Gradcheck, bce_with_logits_large_logits) {
  Worst w{"bce_with_logits_large_logits"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    std::vector<double> v = rand_leaf({2, 5}, seed, 10.0, 40.0).to_vector();
    for (size_t i = 0; i < v.size(); ++i) v[i] = (i + seed) % 2 ? -v[i] : v[i];
    Tensor t = soft_target({2, 5}, seed);
    const Reduction r = kReductions[seed % 3];
    w.check(gradcheck1("bce_with_logits(large)",
                       [r, t](const std::vector<Tensor>& in) { return bce_with_logits(transpose(in[0], 0, 1), transpose(t, 0, 1), r); },
                       {Tensor::from_vector(v, {2, 5}, DType::f64)}, seed));
  }
}

// A probability target along dim (softmax of random logits); on some seeds
// unnormalised (sum != 1), which the gradient formula must handle too.
Tensor prob_target(const Shape& shape, int64_t dim, uint64_t seed, bool normalised) {
  Tensor t = softmax(rand_leaf(shape, seed + 700), dim);
  if (normalised) return t;
  return mul_scalar(t, 1.7);
}

TEST(Gradcheck, cross_entropy_soft) {
  const std::vector<std::pair<Shape, int64_t>> cases = {
      {{4, 5}, 1}, {{2, 3, 2, 2}, 1}, {{3, 4}, -1}, {{5}, 0}, {{2, 4, 3}, 2}, {{3, 2, 3}, 0}, {{1, 6, 1, 2}, 1}, {{2, 2, 5}, -1}};
  Worst w{"cross_entropy_soft"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const auto& [shape, dim] = cases[seed % cases.size()];
    const Reduction r = kReductions[seed % 3];
    Tensor x = rand_leaf(shape, seed);
    Tensor t = prob_target(shape, dim, seed, seed % 4 != 3);
    w.check(gradcheck1("cross_entropy_soft",
                       [t, d = dim, r](const std::vector<Tensor>& in) { return cross_entropy_soft(in[0], t, d, r); },
                       {x}, seed));
  }
}

TEST(Gradcheck, cross_entropy_soft_permuted_input) {
  Worst w{"cross_entropy_soft_permuted_input"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Reduction r = kReductions[seed % 3];
    Tensor x = rand_leaf({3, 2, 4}, seed);                                  // viewed as (4, 3, 2)
    Tensor t = permute(prob_target({4, 3, 2}, 1, seed, true), {1, 2, 0});  // stored like x
    w.check(gradcheck1("cross_entropy_soft(permuted)", [t, r](const std::vector<Tensor>& in) {
      return cross_entropy_soft(permute(in[0], {2, 0, 1}), permute(t, {2, 0, 1}), 1, r);
    }, {x}, seed));
  }
}

// The ill-conditioned regime (near one-hot softmax): large logits (std 8)
// with central differences, and a second probe with Ridders at std 3 (its
// first step, 1e-2 * |x|, is too coarse for |x| ~ 20: see softmax_grad_test.cpp).
void check_ce_scaled(const char* name, double scale, bool ridders) {
  Worst w{name};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    std::vector<double> v = rand_leaf({3, 5}, seed).to_vector();
    for (double& e : v) e *= scale;
    Tensor t = prob_target({3, 5}, 1, seed, true);
    testing::GradcheckOptions opt;
    opt.ridders = ridders;
    w.check(gradcheck1(name, [t](const std::vector<Tensor>& in) { return cross_entropy_soft(in[0], t, 1, Reduction::none); },
                       {Tensor::from_vector(v, {3, 5}, DType::f64)}, seed, opt));
  }
}

TEST(Gradcheck, cross_entropy_soft_large_logits) { check_ce_scaled("cross_entropy_soft(large)", 8.0, false); }
TEST(Gradcheck, cross_entropy_soft_ridders) { check_ce_scaled("cross_entropy_soft(ridders)", 3.0, true); }

// Only the target requires grad (a learned target, as in distillation): it
// alone gets a gradient, -dl/dp.
TEST(Gradcheck, mse_loss_target_only) {
  Tensor p = rand_leaf({2, 3}, 9);
  Worst w{"mse_loss_target_only"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor t = target_near(rand_leaf({2, 3}, seed), seed);
    const Reduction r = kReductions[seed % 3];
    w.check(gradcheck1("mse_loss(target only)", [p, r](const std::vector<Tensor>& in) { return mse_loss(p, in[0], r); },
                       {t}, seed));
  }
}

// ---- errors ----------------------------------------------------------------

void expect_msg(const std::function<void()>& fn, const char* msg) {
  try {
    fn();
    ADD_FAILURE() << "no exception, expected: " << msg;
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), msg);
  }
}

TEST(ShapeErrors, losses_pred_target_mismatch) {
  Tensor a = Tensor::zeros({2, 3}), b = Tensor::zeros({3, 2}), c = Tensor::zeros({2, 3}, DType::f64);
  expect_msg([&] { l1_loss(a, b); }, "l1_loss: pred [2, 3] and target [3, 2] must have the same shape");
  expect_msg([&] { mse_loss(a, b); }, "mse_loss: pred [2, 3] and target [3, 2] must have the same shape");
  expect_msg([&] { bce_with_logits(a, b); }, "bce_with_logits: logits [2, 3] and target [3, 2] must have the same shape");
  expect_msg([&] { cross_entropy_soft(a, b); },
             "cross_entropy_soft: logits [2, 3] and target [3, 2] must have the same shape");
  expect_msg([&] { mse_loss(a, c); },
             "mse_loss: pred float32 [2, 3] and target float64 [2, 3] must have the same dtype");
  expect_msg([&] { cross_entropy_soft(a, a, 2); }, "cross_entropy_soft: class dim 2 out of range for logits [2, 3]");
}

TEST(ShapeErrors, losses_refuse_a_target_that_requires_grad) {
  Tensor x = Tensor::zeros({2, 3}, DType::f64);
  Tensor t = Tensor::zeros({2, 3}, DType::f64).requires_grad_();
  expect_msg([&] { bce_with_logits(x, t); },
             "bce_with_logits: target [2, 3] requires grad, but this op gives the target no gradient: detach() it");
  expect_msg([&] { cross_entropy_soft(x, t); },
             "cross_entropy_soft: target [2, 3] requires grad, but this op gives the target no gradient: detach() it");
  EXPECT_NO_THROW(bce_with_logits(x, t.detach()));
}

}  // namespace
}  // namespace auxft
