// Gradient checks: sigmoid, silu, relu, gelu (with a Ridders probe for
// sigmoid/silu at large |x|, STYLE R14).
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

AUXFT_GRADCHECK_COVERS("sigmoid");
AUXFT_GRADCHECK_COVERS("silu");
AUXFT_GRADCHECK_COVERS("relu");
AUXFT_GRADCHECK_COVERS("gelu");

using Fn = std::function<Tensor(const std::vector<Tensor>&)>;

using Worst = testing::WorstErrors;

// Small NCHW-like shapes with odd sizes: N in 1..3, C in 1..5, H, W in 1..4 (numel capped by the harness cost).
Shape random_shape(uint64_t seed) {
  uint64_t st = seed * 2654435761ULL + 999;
  Shape s = {testing::rand_int(st, 1, 3), testing::rand_int(st, 1, 5), testing::rand_int(st, 1, 4),
             testing::rand_int(st, 1, 4)};
  while (numel_of(s) > 60) s[1] = std::max<int64_t>(1, s[1] - 1), s[3] = std::max<int64_t>(1, s[3] - 1);
  return s;
}

// values * scale with |values| >= gap (random signs).
Tensor leaf_away_from_zero(const Shape& shape, uint64_t seed, double scale, double gap) {
  std::vector<double> v = rand_leaf(shape, seed).to_vector();
  for (double& x : v) {
    x *= scale;
    if (std::abs(x) < gap) x = x >= 0 ? gap : -gap;
  }
  return Tensor::from_vector(v, shape, DType::f64);
}

void check_activation(const char* name, const Fn& f, double scale, double gap = 0.0) {
  Worst w{name};
  for (uint64_t seed : testing::gradcheck_seeds())
    w.check(gradcheck1(name, f, {leaf_away_from_zero(random_shape(seed), seed, scale, gap)}, seed));
}

TEST(Gradcheck, sigmoid) { check_activation("sigmoid", [](const std::vector<Tensor>& v) { return sigmoid(v[0]); }, 3.0); }
TEST(Gradcheck, silu) { check_activation("silu", [](const std::vector<Tensor>& v) { return silu(v[0]); }, 3.0); }
TEST(Gradcheck, gelu) { check_activation("gelu", [](const std::vector<Tensor>& v) { return gelu(v[0]); }, 2.5); }
// relu: inputs at least 0.01 from its kink at 0.
TEST(Gradcheck, relu) { check_activation("relu", [](const std::vector<Tensor>& v) { return relu(v[0]); }, 1.0, 0.01); }

// Large |x| (8..40): the stable forms must keep their (tiny) derivatives
// right, which a naive 1/(1+exp(-x)) loses for x << 0. Central differences
// and a second Ridders probe (smooth op, so R14 allows it).
TEST(Gradcheck, sigmoid_large_abs_x) {
  Worst w{"sigmoid_large_abs_x"}, wr{"sigmoid_large_abs_x(ridders)"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    std::vector<double> v = rand_leaf({3, 5}, seed, 8.0, 40.0).to_vector();
    for (size_t i = 0; i < v.size(); ++i) v[i] = (i + seed) % 2 ? -v[i] : v[i];
    Tensor x = Tensor::from_vector(v, {3, 5}, DType::f64);
    auto f = [](const std::vector<Tensor>& in) { return sigmoid(in[0]); };
    w.check(gradcheck1("sigmoid(large)", f, {x}, seed));
    testing::GradcheckOptions opt;
    opt.ridders = true;
    wr.check(gradcheck1("sigmoid(large, ridders)", f, {x}, seed, opt));
  }
}

TEST(Gradcheck, silu_large_abs_x) {
  Worst w{"silu_large_abs_x(ridders)"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    std::vector<double> v = rand_leaf({2, 7}, seed, 8.0, 40.0).to_vector();
    for (size_t i = 0; i < v.size(); ++i) v[i] = (i + seed) % 2 ? -v[i] : v[i];
    testing::GradcheckOptions opt;
    opt.ridders = true;
    w.check(gradcheck1("silu(large, ridders)", [](const std::vector<Tensor>& in) { return silu(in[0]); },
                       {Tensor::from_vector(v, {2, 7}, DType::f64)}, seed, opt));
  }
}

// Non-contiguous inputs (NCHW viewed as NHWC, as a channels-last consumer would).
TEST(Gradcheck, activation_permuted_input) {
  const std::vector<std::pair<const char*, Fn>> ops = {
      {"sigmoid", [](const std::vector<Tensor>& v) { return sigmoid(permute(v[0], {0, 2, 3, 1})); }},
      {"silu", [](const std::vector<Tensor>& v) { return silu(permute(v[0], {0, 2, 3, 1})); }},
      {"relu", [](const std::vector<Tensor>& v) { return relu(permute(v[0], {0, 2, 3, 1})); }},
      {"gelu", [](const std::vector<Tensor>& v) { return gelu(permute(v[0], {0, 2, 3, 1})); }},
  };
  Worst w{"activation_permuted_input"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const auto& [name, f] = ops[seed % ops.size()];
    w.check(gradcheck1(name, f, {leaf_away_from_zero({2, 3, 2, 3}, seed, 2.0, 0.01)}, seed));
  }
}

// Past the float range of exp: finite outputs and gradients, no NaN.
TEST(ActivationExtremes, sigmoid_and_silu_gradients_stay_finite) {
  for (DType dt : {DType::f32, DType::f64}) {
    Tensor x = Tensor::from_vector({-1000.0, -700.0, -100.0, 100.0, 700.0, 1000.0}, {6}, dt).requires_grad_();
    Tensor y = add(sigmoid(x), silu(x));
    y.backward(Tensor::ones({6}, dt));
    for (double g : x.grad().to_vector()) EXPECT_TRUE(std::isfinite(g)) << dtype_name(dt);
    std::vector<double> s = sigmoid(x.detach()).to_vector();
    EXPECT_EQ(s[0], 0.0);
    EXPECT_EQ(s[5], 1.0);
    std::vector<double> g = x.grad().to_vector();
    EXPECT_EQ(g[0], 0.0);  // sigmoid' + silu' underflow to 0 on the left
    EXPECT_EQ(g[5], 1.0);  // and tend to 0 + 1 on the right
  }
}

}  // namespace
}  // namespace auxft
