// Forward values of batch_norm2d (training with the running-stats update, and
// eval), layer_norm, gather, index_select, concat and chunk against torch 1.13
// (tests/ops/ref/norm_ref.py, float64 references), plus a hand-computed
// batch_norm2d case with its gradient.
//
// Tolerance: |ours - ref| <= tol * max(1, |ref|) per element, tol = 1e-12
// for float64 and 1e-5 for float32 (the float32 inputs are the exact values
// torch saw, upcast, so only our float32 arithmetic is measured).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <exception>
#include <string>

#include "core/kernels/parallel.h"
#include "core/npy.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "tests/support/reference.h"

namespace auxft {
namespace {

class NormRef : public ::testing::Test {
 protected:
  // Runs the reference script once (tests/support/reference.h caches its
  // outputs in the build tree across ctest's one-process-per-TEST runs); a
  // failing script fails every test below with its command.
  static void SetUpTestSuite() {
    try {
      dir_ = testing::reference_dir("tests/ops/ref/norm_ref.py");
    } catch (const std::exception& e) {
      error_ = e.what();
    }
  }
  void SetUp() override { ASSERT_TRUE(error_.empty()) << error_; }

  static Tensor load(const std::string& name) { return load_npy(dir_ + "/" + name + ".npy"); }

  static void expect_close(const Tensor& ours, const Tensor& ref, double tol, const std::string& what) {
    ASSERT_EQ(ours.shape(), ref.shape()) << what;
    const std::vector<double> a = ours.to_vector(), r = ref.to_vector();
    double worst = 0.0;
    size_t at = 0;
    for (size_t i = 0; i < a.size(); ++i) {
      const double e = std::abs(a[i] - r[i]) / std::max(1.0, std::abs(r[i]));
      if (!(e <= worst)) worst = e, at = i;  // NaN counts as worst
    }
    EXPECT_LE(worst, tol) << what << ": element " << at << " is " << a[at] << ", torch " << r[at];
    std::printf("[norm_ref] %-28s max err %.2e (tol %.0e)\n", what.c_str(), worst, tol);
  }

  static std::string dir_, error_;
};
std::string NormRef::dir_, NormRef::error_;

// Training mode: output, and the running stats updated in place.
TEST_F(NormRef, batch_norm2d_training_updates_running_stats) {
  struct Case { const char* name; double tol; bool affine; };
  for (const Case& c : {Case{"bn_train_f64", 1e-12, true}, Case{"bn_train_f32", 1e-5, true},
                        Case{"bn_train_noaffine_f64", 1e-12, false}}) {
    const std::string p = c.name;
    Tensor x = load(p + "_x"), rm = load(p + "_rm"), rv = load(p + "_rv");
    Tensor w = c.affine ? load(p + "_w") : Tensor(), b = c.affine ? load(p + "_b") : Tensor();
    Tensor out = batch_norm2d(x, w, b, rm, rv, true, 0.03, 1e-3);
    EXPECT_EQ(out.dtype(), x.dtype());
    expect_close(out, load(p + "_out"), c.tol, p + " out");
    expect_close(rm, load(p + "_rm_new"), c.tol, p + " running_mean");
    expect_close(rv, load(p + "_rv_new"), c.tol, p + " running_var");
  }
}

TEST_F(NormRef, batch_norm2d_eval_uses_running_stats) {
  for (auto [p, tol] : {std::pair<std::string, double>{"bn_eval_f64", 1e-12}, {"bn_eval_f32", 1e-5}}) {
    Tensor rm = load(p + "_rm"), rv = load(p + "_rv");
    const std::vector<double> rm0 = rm.to_vector(), rv0 = rv.to_vector();
    Tensor out = batch_norm2d(load(p + "_x"), load(p + "_w"), load(p + "_b"), rm, rv, false, 0.03, 1e-3);
    expect_close(out, load(p + "_out"), tol, p + " out");
    EXPECT_EQ(rm.to_vector(), rm0) << "eval must not update running stats";
    EXPECT_EQ(rv.to_vector(), rv0);
  }
}

TEST_F(NormRef, layer_norm) {
  expect_close(layer_norm(load("ln_f64_x"), load("ln_f64_w"), load("ln_f64_b"), 1e-6), load("ln_f64_out"), 1e-12,
               "ln_f64 (D=384)");
  expect_close(layer_norm(load("ln_f32_x"), load("ln_f32_w"), load("ln_f32_b"), 1e-6), load("ln_f32_out"), 1e-5,
               "ln_f32 (D=384)");
  expect_close(layer_norm(load("ln_noaffine_f64_x"), Tensor(), Tensor(), 1e-5), load("ln_noaffine_f64_out"), 1e-12,
               "ln_noaffine_f64");
}

TEST_F(NormRef, gather_and_index_select) {
  for (int d = 0; d < 3; ++d) {
    const std::string p = "gather_d" + std::to_string(d);
    expect_close(gather(load(p + "_x"), d, load(p + "_index")), load(p + "_out"), 0.0, p);
  }
  for (int d = 0; d < 2; ++d) {
    const std::string p = "isel_d" + std::to_string(d);
    expect_close(index_select(load(p + "_x"), d, load(p + "_index")), load(p + "_out"), 0.0, p);
  }
}

TEST_F(NormRef, concat_and_chunk) {
  expect_close(concat({load("cat_a"), load("cat_c")}, 1), load("cat_out"), 0.0, "cat");
  std::vector<Tensor> pieces = chunk(load("chunk_x"), 3, 1);
  ASSERT_EQ(pieces.size(), 3u);
  for (int k = 0; k < 3; ++k)
    expect_close(pieces[k], load("chunk_out" + std::to_string(k)), 0.0, "chunk piece " + std::to_string(k));
}

// x = [1, 2, 3, 4] in one channel: mean 2.5, biased var 1.25, unbiased 5/3,
// xhat = [-3, -1, 1, 3] / sqrt(5). eps = 0 keeps the numbers exact.
TEST(BatchNorm2dHand, training_output_stats_and_gradient) {
  Tensor x = Tensor::from_vector({1, 2, 3, 4}, {1, 1, 2, 2}, DType::f64).requires_grad_();
  Tensor w = Tensor::from_vector({2}, {1}, DType::f64).requires_grad_();
  Tensor b = Tensor::from_vector({1}, {1}, DType::f64).requires_grad_();
  Tensor rm = Tensor::zeros({1}, DType::f64), rv = Tensor::ones({1}, DType::f64);
  Tensor out = batch_norm2d(x, w, b, rm, rv, true, 0.1, 0.0);
  const double s5 = std::sqrt(5.0);
  const std::vector<double> want = {1 - 6 / s5, 1 - 2 / s5, 1 + 2 / s5, 1 + 6 / s5};  // 2 * xhat + 1
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(out.to_vector()[i], want[i], 1e-15);
  EXPECT_NEAR(rm.item(), 0.1 * 2.5, 1e-15);                   // 0.9 * 0 + 0.1 * mean
  EXPECT_NEAR(rv.item(), 0.9 + 0.1 * (5.0 / 3.0), 1e-15);     // unbiased variance
  // dout = [1, 0, 0, 0]: dx = w * rstd * (g - mean(g) - xhat * mean(g * xhat)),
  // rstd = 2 / sqrt(5): dx = (4 / sqrt(5)) * [0.3, -0.4, -0.1, 0.2].
  out.backward(Tensor::from_vector({1, 0, 0, 0}, {1, 1, 2, 2}, DType::f64));
  const std::vector<double> dx = x.grad().to_vector();
  const std::vector<double> want_dx = {1.2 / s5, -1.6 / s5, -0.4 / s5, 0.8 / s5};
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(dx[i], want_dx[i], 1e-15);
  EXPECT_NEAR(w.grad().item(), -3 / s5, 1e-15);  // sum(dout * xhat)
  EXPECT_NEAR(b.grad().item(), 1.0, 1e-15);      // sum(dout)
}

// Eval: out = w * (x - rm) / sqrt(rv) + b = x for rm = 1, rv = 4, w = 2, b = 1;
// dx = w / sqrt(rv) * dout = dout.
TEST(BatchNorm2dHand, eval_output_and_gradient) {
  Tensor x = Tensor::from_vector({1, 2, 3, 4}, {1, 1, 2, 2}, DType::f64).requires_grad_();
  Tensor rm = Tensor::from_vector({1}, {1}, DType::f64), rv = Tensor::from_vector({4}, {1}, DType::f64);
  Tensor out = batch_norm2d(x, Tensor::from_vector({2}, {1}, DType::f64), Tensor::from_vector({1}, {1}, DType::f64),
                            rm, rv, false, 0.1, 0.0);
  EXPECT_EQ(out.to_vector(), (std::vector<double>{1, 2, 3, 4}));
  out.backward(Tensor::from_vector({1, -2, 3, 0.5}, {1, 1, 2, 2}, DType::f64));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<double>{1, -2, 3, 0.5}));
  EXPECT_EQ(rm.item(), 1.0);
  EXPECT_EQ(rv.item(), 4.0);
}

// Inputs big enough for parallel_for to split the work: every op's forward
// and gradients must be bitwise the same with 1 and 2 threads (per-channel /
// per-row / per-block order is fixed), and the scatter-add backward of gather
// must equal a naive sequential loop. float32, the training dtype.
std::vector<std::vector<double>> run_parallel_ops(uint64_t seed) {
  Generator gen(seed);
  auto leaf = [&](const Shape& s) { return Tensor::randn(s, gen).requires_grad_(); };
  std::vector<std::vector<double>> r;
  auto keep = [&](const Tensor& t) { r.push_back(t.to_vector()); };
  auto back = [&](const Tensor& y) { y.backward(Tensor::randn(y.shape(), gen)); keep(y); };

  Tensor x = leaf({2, 8, 64, 64}), w = leaf({8}), b = leaf({8});
  Tensor rm = Tensor::zeros({8}), rv = Tensor::ones({8});
  back(batch_norm2d(x, w, b, rm, rv, true, 0.03, 1e-3));
  for (const Tensor& t : {x.grad(), w.grad(), b.grad(), rm, rv}) keep(t);

  Tensor t = leaf({256, 384}), lw = leaf({384}), lb = leaf({384});
  back(layer_norm(t, lw, lb, 1e-6));
  for (const Tensor& g : {t.grad(), lw.grad(), lb.grad()}) keep(g);

  std::vector<int64_t> sel(3000);
  for (auto& e : sel) e = static_cast<int64_t>(gen.randint(100));
  Tensor xs = leaf({64, 100});
  back(index_select(xs, 1, Tensor::from_indices(sel, {3000})));
  keep(xs.grad());

  std::vector<int64_t> gi(64 * 2000);
  for (auto& e : gi) e = static_cast<int64_t>(gen.randint(100));
  Tensor xg = leaf({64, 100});
  Tensor idx = Tensor::from_indices(gi, {64, 2000});
  Tensor yg = gather(xg, 1, idx);
  Tensor dout = Tensor::randn(yg.shape(), gen);
  yg.backward(dout);
  keep(xg.grad());
  // Naive scatter-add, same per-element order (j ascending).
  std::vector<float> naive(64 * 100, 0.0f);
  const float* g = dout.data<float>();
  for (int64_t o = 0; o < 64; ++o)
    for (int64_t j = 0; j < 2000; ++j) naive[o * 100 + gi[o * 2000 + j]] += g[o * 2000 + j];
  EXPECT_EQ(xg.grad().to_vector(), std::vector<double>(naive.begin(), naive.end()));

  Tensor a = leaf({2, 40, 32, 32}), c = leaf({2, 24, 32, 32});
  std::vector<Tensor> parts = chunk(concat({a, c}, 1), 2, 1);
  back(mul(parts[0], parts[1]));
  for (const Tensor& q : {a.grad(), c.grad()}) keep(q);
  return r;
}

TEST(NormParallel, same_bits_with_one_and_two_threads) {
  const int threads = num_threads();
  set_num_threads(1);
  const auto one = run_parallel_ops(7);
  set_num_threads(2);
  const auto two = run_parallel_ops(7);
  set_num_threads(threads);
  ASSERT_EQ(one.size(), two.size());
  for (size_t i = 0; i < one.size(); ++i) EXPECT_TRUE(one[i] == two[i]) << "result " << i << " differs";
}

}  // namespace
}  // namespace auxft
