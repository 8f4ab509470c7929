// Gradient checks: batch_norm2d in training mode (full VJP through the batch
// mean and variance) and eval mode (affine in x), with and without
// weight/bias, running stats updated or absent, a non-contiguous input, and a
// Ridders second probe for small N*H*W where the op is ill-conditioned (R14).
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;
using testing::GradcheckResult;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("batch_norm2d");

constexpr double kEps = 1e-3, kMomentum = 0.03;  // YOLOv8's BatchNorm2d settings

using WorstError = testing::WorstErrors;

// N in {1,2,3}, C in {1,3,5}, odd H and W; N*H*W > 1 (training needs it).
const std::vector<Shape> kShapes = {{1, 3, 3, 1}, {2, 1, 1, 3}, {3, 5, 1, 1}, {1, 5, 3, 3},
                                    {2, 3, 1, 1}, {3, 1, 3, 3}, {2, 5, 1, 3}, {1, 1, 5, 3}};

// Leaves: x, then weight and/or bias depending on the seed (seed % 4: 0 none,
// 1 weight only, 2 bias only, 3 both), so the undefined = 1 / 0 paths run too.
struct Case {
  std::vector<Tensor> leaves;
  bool has_w, has_b;
};
Case make_case(const Shape& s, uint64_t seed) {
  Case c{{}, seed % 4 == 1 || seed % 4 == 3, seed % 4 >= 2};
  // Shifted mean for odd seeds: the statistics must not rely on mean ~ 0.
  c.leaves.push_back(seed % 2 ? rand_leaf(s, seed, -1.0, 3.0) : rand_leaf(s, seed));
  if (c.has_w) c.leaves.push_back(rand_leaf({s[1]}, seed + 50, 0.5, 1.5));
  if (c.has_b) c.leaves.push_back(rand_leaf({s[1]}, seed + 60));
  return c;
}

Tensor call_bn(const Case& c, const std::vector<Tensor>& v, const Tensor& x, const Tensor& rm, const Tensor& rv,
               bool training) {
  size_t k = 1;
  Tensor w = c.has_w ? v[k++] : Tensor();
  Tensor b = c.has_b ? v[k++] : Tensor();
  return batch_norm2d(x, w, b, rm, rv, training, kMomentum, kEps);
}

TEST(Gradcheck, batch_norm2d_training) {
  WorstError worst{"batch_norm2d_training"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Shape& s = kShapes[seed % kShapes.size()];
    Case c = make_case(s, seed);
    // Running stats for half the seeds: updated on every forward call, which
    // must not change the training-mode output.
    Tensor rm = seed % 3 ? Tensor::zeros({s[1]}, DType::f64) : Tensor();
    Tensor rv = seed % 3 ? Tensor::ones({s[1]}, DType::f64) : Tensor();
    worst.add(gradcheck1("batch_norm2d(train)", [&](const std::vector<Tensor>& v) {
      return call_bn(c, v, v[0], rm, rv, true);
    }, c.leaves, seed));
  }
}

TEST(Gradcheck, batch_norm2d_eval) {
  WorstError worst{"batch_norm2d_eval"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Shape& s = kShapes[(seed + 3) % kShapes.size()];
    Case c = make_case(s, seed);
    Tensor rm = rand_leaf({s[1]}, seed + 70);
    Tensor rv = rand_leaf({s[1]}, seed + 80, 0.2, 2.0);
    worst.add(gradcheck1("batch_norm2d(eval)", [&](const std::vector<Tensor>& v) {
      return call_bn(c, v, v[0], rm, rv, false);
    }, c.leaves, seed));
  }
}

// x is a constant: only weight and bias get gradients (x's slot is undefined).
TEST(Gradcheck, batch_norm2d_params_only) {
  WorstError worst{"batch_norm2d_params_only"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Shape& s = kShapes[seed % kShapes.size()];
    Tensor x = rand_leaf(s, seed);
    Tensor w = rand_leaf({s[1]}, seed + 50, 0.5, 1.5), b = rand_leaf({s[1]}, seed + 60);
    const bool training = seed % 2;
    Tensor rm = rand_leaf({s[1]}, seed + 70), rv = rand_leaf({s[1]}, seed + 80, 0.2, 2.0);
    worst.add(gradcheck1("batch_norm2d(params)", [&](const std::vector<Tensor>& v) {
      return batch_norm2d(x, v[0], v[1], rm, rv, training, kMomentum, kEps);
    }, {w, b}, seed));
  }
}

// A permuted (N,H,C,W) leaf viewed as (N,C,H,W): the op copies it first.
TEST(Gradcheck, batch_norm2d_noncontiguous) {
  WorstError worst{"batch_norm2d_noncontiguous"};
  for (uint64_t seed : {1, 2}) {  // seed 1 training, seed 2 eval
    Tensor x = rand_leaf({2, 3, 3, 1}, seed);  // (N,H,C,W)
    Tensor w = rand_leaf({3}, seed + 50, 0.5, 1.5), b = rand_leaf({3}, seed + 60);
    Tensor rm = rand_leaf({3}, seed + 70), rv = rand_leaf({3}, seed + 80, 0.2, 2.0);
    worst.add(gradcheck1("batch_norm2d(permuted)", [&](const std::vector<Tensor>& v) {
      return batch_norm2d(permute(v[0], {0, 2, 1, 3}), v[1], v[2], rm, rv, seed == 1, kMomentum, kEps);
    }, {x, w, b}, seed));
  }
}

// Bigger than the full-Jacobian limit: fast mode (v^T J u).
TEST(Gradcheck, batch_norm2d_fast_mode) {
  WorstError worst{"batch_norm2d_fast_mode"};
  for (uint64_t seed : {1, 2}) {
    Tensor x = rand_leaf({2, 4, 5, 7}, seed, -1.0, 3.0);
    Tensor w = rand_leaf({4}, seed + 50, 0.5, 1.5), b = rand_leaf({4}, seed + 60);
    auto r = gradcheck1("batch_norm2d(fast)", [&](const std::vector<Tensor>& v) {
      return batch_norm2d(v[0], v[1], v[2], Tensor(), Tensor(), true, kMomentum, kEps);
    }, {x, w, b}, seed);
    EXPECT_TRUE(r.fast_mode);
    worst.add(r);
  }
}

// R14: with a small M = N*H*W the Jacobian is ill-conditioned (each channel's
// block has the null vectors 1 and xhat, so its entries cancel); Ridders'
// extrapolation gives a second, independent numerical reference. M = 3..5
// here. Not M = 2: there out = w * sign(d) * |d| / sqrt(d^2 + eps) with
// d = (x_0 - x_1) / 2, a step smoothed over ~sqrt(eps) = 0.03, and Ceres'
// Ridders starts at a step of max(1e-2, 1e-2 |x|) * 2^5 >= 0.32 that jumps
// across it as across a kink (seen: rel err 0.95 where central differences
// agree). M = 2 is covered by central differences in batch_norm2d_training.
TEST(Gradcheck, batch_norm2d_ridders) {
  WorstError worst{"batch_norm2d_ridders"};
  const std::vector<Shape> small = {{1, 2, 1, 3}, {3, 3, 1, 1}, {1, 1, 5, 1}, {1, 5, 3, 1}};
  testing::GradcheckOptions opts;
  opts.ridders = true;
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Shape& s = small[seed % small.size()];
    Tensor x = rand_leaf(s, seed);
    Tensor w = rand_leaf({s[1]}, seed + 50, 0.5, 1.5), b = rand_leaf({s[1]}, seed + 60);
    worst.add(gradcheck1("batch_norm2d(ridders)", [&](const std::vector<Tensor>& v) {
      return batch_norm2d(v[0], v[1], v[2], Tensor(), Tensor(), true, kMomentum, kEps);
    }, {x, w, b}, seed, opts));
  }
}

TEST(ShapeErrors, batch_norm2d_names_op_and_shapes) {
  auto expect_msg = [](auto&& fn, const std::vector<std::string>& parts) {
    try {
      fn();
      ADD_FAILURE() << "no exception";
    } catch (const std::invalid_argument& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind("batch_norm2d: ", 0), 0u) << m;
      for (const auto& p : parts) EXPECT_NE(m.find(p), std::string::npos) << m << " lacks " << p;
    }
  };
  const Tensor x = Tensor::zeros({2, 3, 4, 4});
  expect_msg([&] { batch_norm2d(Tensor::zeros({2, 3, 4}), {}, {}, {}, {}, true, 0.1, 1e-5); }, {"[2, 3, 4]"});
  expect_msg([&] { batch_norm2d(x, Tensor::ones({4}), {}, {}, {}, true, 0.1, 1e-5); },
             {"weight", "[4]", "[2, 3, 4, 4]"});
  expect_msg([&] { batch_norm2d(x, {}, Tensor::ones({3}, DType::f64), {}, {}, true, 0.1, 1e-5); },
             {"bias", "float64", "float32"});
  expect_msg([&] { batch_norm2d(x, {}, {}, Tensor::zeros({2}), Tensor::ones({3}), true, 0.1, 1e-5); },
             {"running_mean", "[2]"});
  expect_msg([&] { batch_norm2d(x, {}, {}, {}, {}, false, 0.1, 1e-5); }, {"eval", "[2, 3, 4, 4]"});
  expect_msg([&] { batch_norm2d(Tensor::zeros({1, 3, 1, 1}), {}, {}, {}, {}, true, 0.1, 1e-5); },
             {"more than 1 value", "[1, 3, 1, 1]"});
}

}  // namespace
}  // namespace auxft
