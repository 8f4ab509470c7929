// Gradient checks: neg, add_scalar, mul_scalar, pow, exp, log, sqrt, abs, clamp, tanh.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;
using testing::GradcheckResult;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("neg");
AUXFT_GRADCHECK_COVERS("add_scalar");
AUXFT_GRADCHECK_COVERS("mul_scalar");
AUXFT_GRADCHECK_COVERS("pow");
AUXFT_GRADCHECK_COVERS("exp");
AUXFT_GRADCHECK_COVERS("log");
AUXFT_GRADCHECK_COVERS("sqrt");
AUXFT_GRADCHECK_COVERS("abs");
AUXFT_GRADCHECK_COVERS("clamp");
AUXFT_GRADCHECK_COVERS("tanh");

constexpr double kInf = std::numeric_limits<double>::infinity();
using Fn = std::function<Tensor(const std::vector<Tensor>&)>;

using Worst = testing::WorstErrors;

// A random small shape (rank 1..3, sizes 1..5 with odd ones) from the seed.
Shape random_shape(uint64_t seed) {
  uint64_t st = seed * 2654435761ULL + 12345;
  const int64_t rank = testing::rand_int(st, 1, 3);
  Shape s;
  for (int64_t i = 0; i < rank; ++i) s.push_back(testing::rand_int(st, 1, 5));
  return s;
}

// Values with |x| in [lo, hi] and random signs.
Tensor signed_leaf(const Shape& shape, uint64_t seed, double lo, double hi) {
  std::vector<double> mag = rand_leaf(shape, seed, lo, hi).to_vector();
  std::vector<double> sgn = rand_leaf(shape, seed + 1000, -1.0, 1.0).to_vector();
  for (size_t i = 0; i < mag.size(); ++i) mag[i] = sgn[i] < 0 ? -mag[i] : mag[i];
  return Tensor::from_vector(mag, shape, DType::f64);
}

// N(0, scale^2) values, each moved to at least `gap` from every kink (keeping its side).
Tensor leaf_avoiding(const Shape& shape, uint64_t seed, const std::vector<double>& kinks, double gap,
                     double scale = 1.0) {
  std::vector<double> v = rand_leaf(shape, seed).to_vector();
  for (double& x : v) {
    x *= scale;
    for (double k : kinks)
      if (std::abs(x - k) < gap) x = x >= k ? k + gap : k - gap;
  }
  return Tensor::from_vector(v, shape, DType::f64);
}

void check_elementwise(const char* name, const Fn& f, double lo = 0.0, double hi = 0.0) {
  Worst w{name};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = (lo == 0.0 && hi == 0.0) ? rand_leaf(random_shape(seed), seed) : rand_leaf(random_shape(seed), seed, lo, hi);
    w.check(gradcheck1(name, f, {x}, seed));
  }
}

TEST(Gradcheck, neg) { check_elementwise("neg", [](const std::vector<Tensor>& v) { return neg(v[0]); }); }

TEST(Gradcheck, add_scalar) {
  check_elementwise("add_scalar", [](const std::vector<Tensor>& v) { return add_scalar(v[0], 0.7); });
}

TEST(Gradcheck, mul_scalar) {
  check_elementwise("mul_scalar", [](const std::vector<Tensor>& v) { return mul_scalar(v[0], -1.3); });
}

TEST(Gradcheck, exp) { check_elementwise("exp", [](const std::vector<Tensor>& v) { return exp(v[0]); }); }
TEST(Gradcheck, log) { check_elementwise("log", [](const std::vector<Tensor>& v) { return log(v[0]); }, 0.2, 3.0); }
TEST(Gradcheck, sqrt) { check_elementwise("sqrt", [](const std::vector<Tensor>& v) { return sqrt(v[0]); }, 0.2, 3.0); }
TEST(Gradcheck, tanh) {
  check_elementwise("tanh", [](const std::vector<Tensor>& v) { return tanh(mul_scalar(v[0], 1.5)); });
}

// Integer exponents: any sign of x (kept away from 0, where negative powers blow up).
TEST(Gradcheck, pow_integer) {
  const double ps[] = {2.0, 3.0, -1.0, -2.0, 0.0, 1.0, 4.0, 5.0};
  Worst w{"pow_integer"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const double p = ps[seed % 8];
    Tensor x = signed_leaf(random_shape(seed), seed, 0.3, 2.0);
    w.check(gradcheck1("pow", [p](const std::vector<Tensor>& v) { return pow(v[0], p); }, {x}, seed));
  }
}

// Non-integer exponents: x > 0 only.
TEST(Gradcheck, pow_fractional) {
  const double ps[] = {0.5, 1.7, -0.3, 2.5, -1.5, 0.25, 3.3, 1.0 / 3.0};
  Worst w{"pow_fractional"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const double p = ps[seed % 8];
    Tensor x = rand_leaf(random_shape(seed), seed, 0.2, 2.0);
    w.check(gradcheck1("pow", [p](const std::vector<Tensor>& v) { return pow(v[0], p); }, {x}, seed));
  }
}

TEST(Gradcheck, abs) {
  Worst w{"abs"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = signed_leaf(random_shape(seed), seed, 0.01, 2.0);
    w.check(gradcheck1("abs", [](const std::vector<Tensor>& v) { return abs(v[0]); }, {x}, seed));
  }
}

// Both bounds, one bound (the other infinite), and no bound at all.
TEST(Gradcheck, clamp) {
  const std::pair<double, double> bounds[] = {{-0.5, 0.8}, {-kInf, 0.3}, {-0.2, kInf}, {-kInf, kInf},
                                              {0.1, 0.1 + 1e-1}, {-1.0, 1.0}, {0.0, kInf}, {-kInf, -0.4}};
  Worst w{"clamp"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const auto [lo, hi] = bounds[seed % 8];
    std::vector<double> kinks;
    if (std::isfinite(lo)) kinks.push_back(lo);
    if (std::isfinite(hi)) kinks.push_back(hi);
    Tensor x = leaf_avoiding(random_shape(seed), seed, kinks, 0.01);
    w.check(gradcheck1("clamp", [lo = lo, hi = hi](const std::vector<Tensor>& v) { return clamp(v[0], lo, hi); },
                       {x}, seed));
  }
}

// Non-contiguous inputs: each op applied to a permuted view.
TEST(Gradcheck, unary_permuted_input) {
  const std::vector<std::pair<const char*, Fn>> ops = {
      {"tanh", [](const std::vector<Tensor>& v) { return tanh(v[0]); }},
      {"pow", [](const std::vector<Tensor>& v) { return pow(v[0], 1.7); }},
      {"clamp", [](const std::vector<Tensor>& v) { return clamp(v[0], 0.4, 1.5); }},
      {"log", [](const std::vector<Tensor>& v) { return log(v[0]); }},
      {"sqrt", [](const std::vector<Tensor>& v) { return sqrt(v[0]); }},
      {"abs", [](const std::vector<Tensor>& v) { return abs(v[0]); }},
      {"exp", [](const std::vector<Tensor>& v) { return exp(v[0]); }},
      {"mul_scalar", [](const std::vector<Tensor>& v) { return mul_scalar(v[0], 2.5); }},
  };
  Worst w{"unary_permuted_input"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const auto& [name, op] = ops[seed % ops.size()];
    // Positive inputs (for log/sqrt/pow), at least 0.01 away from clamp's bounds.
    std::vector<double> v = rand_leaf({2, 3, 4}, seed).to_vector();
    for (double& e : v) {
      e = std::abs(e) + 0.2;
      for (double k : {0.4, 1.5})
        if (std::abs(e - k) < 0.01) e = e >= k ? k + 0.01 : k - 0.01;
    }
    Tensor x = Tensor::from_vector(v, {2, 3, 4}, DType::f64);
    w.check(gradcheck1(name, [&op = op](const std::vector<Tensor>& in) { return op({permute(in[0], {2, 0, 1})}); },
                       {x}, seed));
  }
}

// Kinks: the gradient at the kink itself is what torch gives.
TEST(UnaryKinks, abs_gradient_is_zero_at_zero) {
  Tensor x = Tensor::from_vector({-2.0, 0.0, 3.0}, {3}, DType::f64).requires_grad_();
  abs(x).backward(Tensor::ones({3}, DType::f64));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<double>{-1.0, 0.0, 1.0}));
}

TEST(UnaryKinks, clamp_gradient_passes_at_both_bounds) {
  Tensor x = Tensor::from_vector({-1.0, -0.5, 0.0, 0.5, 1.0}, {5}, DType::f64).requires_grad_();
  Tensor y = clamp(x, -0.5, 0.5);
  EXPECT_EQ(y.to_vector(), (std::vector<double>{-0.5, -0.5, 0.0, 0.5, 0.5}));
  y.backward(Tensor::ones({5}, DType::f64));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<double>{0.0, 1.0, 1.0, 1.0, 0.0}));
}

TEST(UnaryKinks, pow_zero_exponent_has_zero_gradient) {
  Tensor x = Tensor::from_vector({0.0, 2.0}, {2}, DType::f64).requires_grad_();
  Tensor y = pow(x, 0.0);
  EXPECT_EQ(y.to_vector(), (std::vector<double>{1.0, 1.0}));
  y.backward(Tensor::ones({2}, DType::f64));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<double>{0.0, 0.0}));
}

TEST(ShapeErrors, pow_fractional_exponent_needs_positive_input) {
  Tensor x = Tensor::from_vector({1.0, -2.0, 3.0}, {3}, DType::f64);
  try {
    pow(x, 0.5);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "pow: non-integer exponent 0.5 needs x > 0, but x[1] = -2 in a tensor of shape [3]");
  }
  EXPECT_NO_THROW(pow(x, 3.0));   // integer exponents take any sign
  EXPECT_NO_THROW(pow(x, -1.0));
}

TEST(ShapeErrors, clamp_bounds_must_be_an_interval) {
  try {
    clamp(Tensor::zeros({2, 3}), 1.0, -1.0);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "clamp: bounds [1, -1] are not an interval (input shape [2, 3])");
  }
}

TEST(ShapeErrors, unary_rejects_int64) {
  try {
    exp(Tensor::from_indices({1, 2}, {2}));
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "exp: unsupported dtype int64");
  }
}

}  // namespace
}  // namespace auxft
