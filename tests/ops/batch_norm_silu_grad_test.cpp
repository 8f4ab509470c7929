// batch_norm_silu: f64 gradient checks (training and eval, with and without
// weight/bias, odd shapes), and the fused op against the unfused chain
// silu(batch_norm2d(x)) it replaces in nn::Conv: forward output, running
// statistics and every gradient, float and double, training and eval.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "core/ops/ops.h"
#include "core/random.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("batch_norm_silu");

constexpr double kEps = 1e-3, kMomentum = 0.03;  // YOLOv8's BatchNorm2d settings

// Odd N, C, H, W; N*H*W > 1 (training needs it).
const std::vector<Shape> kShapes = {{1, 3, 3, 1}, {2, 1, 1, 3}, {3, 5, 1, 1}, {1, 5, 3, 3},
                                    {3, 1, 3, 3}, {2, 5, 1, 3}, {1, 1, 5, 3}, {3, 3, 1, 3}};

// Leaves x [, weight] [, bias]: seed % 4 picks none / weight / bias / both,
// so the undefined = 1 / 0 paths run too. Odd seeds shift x's mean.
std::vector<Tensor> leaves_for(const Shape& s, uint64_t seed, bool& has_w, bool& has_b) {
  has_w = seed % 4 == 1 || seed % 4 == 3;
  has_b = seed % 4 >= 2;
  std::vector<Tensor> v{seed % 2 ? rand_leaf(s, seed, -1.0, 3.0) : rand_leaf(s, seed)};
  if (has_w) v.push_back(rand_leaf({s[1]}, seed + 50, 0.5, 1.5));
  if (has_b) v.push_back(rand_leaf({s[1]}, seed + 60));
  return v;
}

void run_gradcheck(bool training, const char* name) {
  testing::WorstErrors worst{name};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Shape& s = kShapes[(seed + (training ? 0 : 3)) % kShapes.size()];
    bool has_w = false, has_b = false;
    const std::vector<Tensor> leaves = leaves_for(s, seed, has_w, has_b);
    // Running stats for two seeds in three in training (updated by every call,
    // which must not change the output); always in eval.
    const bool with_running = !training || seed % 3;
    Tensor rm = with_running ? rand_leaf({s[1]}, seed + 70).detach() : Tensor();
    Tensor rv = with_running ? rand_leaf({s[1]}, seed + 80, 0.2, 2.0).detach() : Tensor();
    worst.add(gradcheck1(name, [&](const std::vector<Tensor>& v) {
      size_t k = 1;
      const Tensor w = has_w ? v[k++] : Tensor(), b = has_b ? v[k++] : Tensor();
      return batch_norm_silu(v[0], w, b, rm, rv, training, kMomentum, kEps);
    }, leaves, seed));
  }
}

TEST(Gradcheck, batch_norm_silu_training) { run_gradcheck(true, "batch_norm_silu(train)"); }
TEST(Gradcheck, batch_norm_silu_eval) { run_gradcheck(false, "batch_norm_silu(eval)"); }

// Bigger than the full-Jacobian limit (fast mode) and spatial planes longer
// than the 16 sum lanes, with a 5-element tail per plane.
TEST(Gradcheck, batch_norm_silu_fast_mode_long_planes) {
  testing::WorstErrors worst{"batch_norm_silu_fast_mode"};
  for (uint64_t seed : {1, 2}) {
    Tensor x = rand_leaf({3, 2, 3, 7}, seed, -2.0, 2.0);
    Tensor w = rand_leaf({2}, seed + 50, 0.5, 1.5), b = rand_leaf({2}, seed + 60);
    const Tensor rm = rand_leaf({2}, seed + 70).detach(), rv = rand_leaf({2}, seed + 80, 0.2, 2.0).detach();
    auto r = gradcheck1("batch_norm_silu(fast)", [&](const std::vector<Tensor>& v) {  // seed 1 train, 2 eval
      return batch_norm_silu(v[0], v[1], v[2], rm, rv, seed == 1, kMomentum, kEps);
    }, {x, w, b}, seed);
    EXPECT_TRUE(r.fast_mode);
    worst.add(r);
  }
}

// ---- fused against the unfused chain ---------------------------------------

struct Outcome {
  Tensor out, rm, rv, dx, dw, db;
};

// One forward + backward with cotangent g, from fresh copies of the inputs.
Outcome run_chain(bool fused, const Tensor& x0, const Tensor& w0, const Tensor& b0, const Tensor& rm0,
                  const Tensor& rv0, const Tensor& g, bool training) {
  Tensor x = x0.clone().requires_grad_(), w = w0.clone().requires_grad_(), b = b0.clone().requires_grad_();
  Outcome o{Tensor(), rm0.clone(), rv0.clone(), Tensor(), Tensor(), Tensor()};
  o.out = fused ? batch_norm_silu(x, w, b, o.rm, o.rv, training, kMomentum, kEps)
                : silu(batch_norm2d(x, w, b, o.rm, o.rv, training, kMomentum, kEps));
  o.out.backward(g);
  o.dx = x.grad();
  o.dw = w.grad();
  o.db = b.grad();
  return o;
}

// max |a - b| / (1 + max |b|).
double scaled_diff(const Tensor& a, const Tensor& b) {
  const std::vector<double> va = a.to_vector(), vb = b.to_vector();
  double d = 0.0, m = 0.0;
  for (size_t i = 0; i < va.size(); ++i) {
    d = std::max(d, std::fabs(va[i] - vb[i]));
    m = std::max(m, std::fabs(vb[i]));
  }
  return d / (1.0 + m);
}

void compare_with_chain(DType dt, bool training, const Shape& s, uint64_t seed) {
  Generator gen(seed);
  // Shifted, spread input so that SiLU sees both signs and its saturated tails.
  const Tensor x = Tensor::rand(s, gen, -3.0, 5.0, dt);
  const Tensor w = Tensor::rand({s[1]}, gen, 0.5, 1.5, dt), b = Tensor::rand({s[1]}, gen, -1.0, 1.0, dt);
  const Tensor rm = Tensor::rand({s[1]}, gen, -1.0, 1.0, dt), rv = Tensor::rand({s[1]}, gen, 0.5, 2.0, dt);
  const Tensor g = Tensor::randn(s, gen, dt);
  const Outcome u = run_chain(false, x, w, b, rm, rv, g, training);
  const Outcome f = run_chain(true, x, w, b, rm, rv, g, training);
  const std::string where = std::string(dtype_name(dt)) + (training ? " train " : " eval ") + shape_str(s);
  // Forward and running stats: the same expressions in the same order.
  EXPECT_EQ(f.out.to_vector(), u.out.to_vector()) << where;
  EXPECT_EQ(f.rm.to_vector(), u.rm.to_vector()) << where;
  EXPECT_EQ(f.rv.to_vector(), u.rv.to_vector()) << where;
  // Gradients: dy is bitwise silu's, the sums differ only in double rounding,
  // which may move the final rounding to the dtype by one ulp.
  const double tol = dt == DType::f32 ? 2e-6 : 1e-13;
  EXPECT_LE(scaled_diff(f.dx, u.dx), tol) << where;
  EXPECT_LE(scaled_diff(f.dw, u.dw), tol) << where;
  EXPECT_LE(scaled_diff(f.db, u.db), tol) << where;
}

TEST(BatchNormSilu, matches_the_unfused_chain_float_and_double_train_and_eval) {
  const std::vector<Shape> shapes = {{3, 5, 7, 9}, {1, 3, 17, 1}, {2, 4, 5, 33}, {4, 2, 1, 1}};
  uint64_t seed = 11;
  for (DType dt : {DType::f32, DType::f64})
    for (bool training : {true, false})
      for (const Shape& s : shapes) compare_with_chain(dt, training, s, seed++);
}

TEST(BatchNormSilu, updates_running_stats_like_batch_norm2d) {
  // Hand-computed: channel values {1, 3} -> mean 2, biased var 1, unbiased 2.
  Tensor x = Tensor::from_vector({1.0, 3.0}, {1, 1, 1, 2});
  Tensor rm = Tensor::zeros({1}), rv = Tensor::ones({1});
  const Tensor y = batch_norm_silu(x, Tensor(), Tensor(), rm, rv, true, 0.5, 0.0);
  EXPECT_DOUBLE_EQ(rm.to_vector()[0], 1.0);   // 0.5 * 0 + 0.5 * 2
  EXPECT_DOUBLE_EQ(rv.to_vector()[0], 1.5);   // 0.5 * 1 + 0.5 * 2
  const double s1 = 1.0 / (1.0 + std::exp(-1.0));  // xhat = -1, +1
  EXPECT_NEAR(y.to_vector()[0], -(1.0 - s1), 1e-6);
  EXPECT_NEAR(y.to_vector()[1], s1, 1e-6);
}

TEST(ShapeErrors, batch_norm_silu_names_op_and_shapes) {
  auto message = [](auto&& fn) -> std::string {
    try {
      fn();
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "no exception";
  };
  const Tensor x = Tensor::zeros({2, 3, 4, 4});
  std::string m = message([&] { batch_norm_silu(x, Tensor::ones({4}), {}, {}, {}, true, 0.1, 1e-5); });
  EXPECT_EQ(m.rfind("batch_norm_silu: ", 0), 0u) << m;
  EXPECT_NE(m.find("[4]"), std::string::npos) << m;
  m = message([&] { batch_norm_silu(x, {}, {}, {}, {}, false, 0.1, 1e-5); });
  EXPECT_NE(m.find("eval"), std::string::npos) << m;
  m = message([&] { batch_norm_silu(Tensor::zeros({1, 3, 1, 1}), {}, {}, {}, {}, true, 0.1, 1e-5); });
  EXPECT_NE(m.find("more than 1 value"), std::string::npos) << m;
}

}  // namespace
}  // namespace auxft
