// Forward values of the activation, softmax and loss ops against torch 1.13
// (tests/ops/ref/elementwise_ref.py: float64 references; float64 results to
// 1e-12 relative, float32 results to 1e-6 relative), plus hand-computed
// cases and a long float32 run through the vectorised / threaded paths.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>
#include <string>

#include "core/npy.h"
#include "core/ops/ops.h"
#include "tests/support/reference.h"

namespace auxft {
namespace {

Reduction parse_reduction(const std::string& s) {
  if (s == "mean") return Reduction::mean;
  if (s == "sum") return Reduction::sum;
  return Reduction::none;
}

Tensor run_case(const std::string& op, const Tensor& x, const Tensor& t, int64_t dim, Reduction r) {
  if (op == "gelu") return gelu(x);
  if (op == "silu") return silu(x);
  if (op == "sigmoid") return sigmoid(x);
  if (op == "softmax") return softmax(x, dim);
  if (op == "log_softmax") return log_softmax(x, dim);
  if (op == "bce_with_logits") return bce_with_logits(x, t, r);
  if (op == "cross_entropy_soft") return cross_entropy_soft(x, t, dim, r);
  ADD_FAILURE() << "unknown op in manifest: " << op;
  return x;
}

TEST(ElementwiseForward, matches_torch_reference) {
  // Cached in the build tree; a failing script throws with its command (a test failure).
  const std::string dir = testing::reference_dir("tests/ops/ref/elementwise_ref.py");
  std::ifstream manifest(dir + "/manifest.txt");
  ASSERT_TRUE(manifest.good()) << "no manifest in " << dir;
  std::string line;
  int cases = 0;
  double worst64 = 0.0, worst32 = 0.0;
  while (std::getline(manifest, line)) {
    std::istringstream in(line);
    std::string name, op, dtype, red;
    int64_t dim = 0;
    ASSERT_TRUE(in >> name >> op >> dtype >> dim >> red) << line;
    const bool f32 = dtype == "float32";
    const Tensor x = load_npy(dir + "/" + name + "_x.npy");
    ASSERT_EQ(x.dtype(), f32 ? DType::f32 : DType::f64) << name;
    Tensor t;
    if (op == "bce_with_logits" || op == "cross_entropy_soft") t = load_npy(dir + "/" + name + "_t.npy");
    const Tensor ref = load_npy(dir + "/" + name + "_y.npy");
    const Tensor y = run_case(op, x, t, dim, parse_reduction(red));
    ASSERT_EQ(y.shape(), ref.shape()) << name;
    ASSERT_EQ(y.dtype(), x.dtype()) << name;
    const std::vector<double> a = y.to_vector(), r = ref.to_vector();
    const double tol = f32 ? 1e-6 : 1e-12;
    int bad = 0;
    for (size_t i = 0; i < a.size(); ++i) {
      // float32: against the reference rounded to float32 (what an exact
      // float32 kernel returns; e.g. sigmoid(-700) = 9.9e-305 rounds to 0).
      const double want = f32 ? static_cast<double>(static_cast<float>(r[i])) : r[i];
      const double err = std::abs(a[i] - want);
      const double rel = want == 0.0 ? (err == 0.0 ? 0.0 : INFINITY) : err / std::abs(want);
      (f32 ? worst32 : worst64) = std::max(f32 ? worst32 : worst64, rel);
      if (!(err <= tol * std::abs(want)) && bad++ < 5)
        ADD_FAILURE() << name << " [" << i << "]: got " << a[i] << ", torch " << r[i] << " (rel err " << rel
                      << ", tolerance " << tol << ")";
    }
    ++cases;
  }
  EXPECT_GE(cases, 50);
  std::printf("[forward] %d cases vs torch: worst rel err float64 %.2e, float32 %.2e\n", cases, worst64, worst32);
}

// ---- hand-computed ---------------------------------------------------------

TEST(ElementwiseForward, softmax_hand_computed) {
  // exps 1, 2, 5 (and 3, 1): softmax = 1/8, 2/8, 5/8 (and 3/4, 1/4).
  for (DType dt : {DType::f64, DType::f32}) {
    const double tol = dt == DType::f64 ? 1e-15 : 1e-7;
    Tensor x = Tensor::from_vector({0.0, std::log(2.0), std::log(5.0)}, {3}, dt);
    std::vector<double> y = softmax(x, 0).to_vector();
    EXPECT_NEAR(y[0], 0.125, tol);
    EXPECT_NEAR(y[1], 0.25, tol);
    EXPECT_NEAR(y[2], 0.625, tol);
    std::vector<double> ly = log_softmax(x, -1).to_vector();
    EXPECT_NEAR(ly[2], std::log(0.625), tol);
    // Along dim 0 of a (2, 2): columns (log 3, 0) and (0, 0).
    Tensor z = Tensor::from_vector({std::log(3.0), 0.0, 0.0, 0.0}, {2, 2}, dt);
    std::vector<double> zs = softmax(z, 0).to_vector();
    EXPECT_NEAR(zs[0], 0.75, tol);
    EXPECT_NEAR(zs[1], 0.5, tol);
    EXPECT_NEAR(zs[2], 0.25, tol);
    EXPECT_NEAR(zs[3], 0.5, tol);
    // Logits of 1e4: no overflow (exp(1e4) is inf in both dtypes).
    std::vector<double> big = softmax(Tensor::from_vector({1e4, 1e4}, {2}, dt), 0).to_vector();
    EXPECT_EQ(big[0], 0.5);
  }
}

TEST(ElementwiseForward, losses_hand_computed) {
  Tensor p = Tensor::from_vector({1.0, -2.0, 0.5, 4.0}, {2, 2}, DType::f64);
  Tensor t = Tensor::from_vector({0.0, 1.0, 0.5, 2.0}, {2, 2}, DType::f64);
  // |d| = 1, 3, 0, 2; d^2 = 1, 9, 0, 4.
  EXPECT_EQ(l1_loss(p, t).item(), 1.5);
  EXPECT_EQ(l1_loss(p, t, Reduction::sum).item(), 6.0);
  EXPECT_EQ(mse_loss(p, t).item(), 3.5);
  EXPECT_EQ(mse_loss(p, t, Reduction::none).to_vector(), (std::vector<double>{1, 9, 0, 4}));
  // bce(0, t) = log 2 for any t; bce(log 3, 1) = log(4/3); bce(-log 3, 1) = log 4.
  Tensor x = Tensor::from_vector({0.0, 0.0, std::log(3.0), -std::log(3.0)}, {4}, DType::f64);
  Tensor tb = Tensor::from_vector({0.0, 0.7, 1.0, 1.0}, {4}, DType::f64);
  std::vector<double> b = bce_with_logits(x, tb, Reduction::none).to_vector();
  EXPECT_NEAR(b[0], std::log(2.0), 1e-15);
  EXPECT_NEAR(b[1], std::log(2.0), 1e-15);
  EXPECT_NEAR(b[2], std::log(4.0 / 3.0), 1e-15);
  EXPECT_NEAR(b[3], std::log(4.0), 1e-15);
  // cross entropy: logits (0, log 3) -> probs (1/4, 3/4); target (1/2, 1/2):
  // loss = -(log 1/4 + log 3/4) / 2 = log(16/3) / 2. Two rows -> mean = that.
  Tensor lg = Tensor::from_vector({0.0, std::log(3.0), std::log(3.0), 0.0}, {2, 2}, DType::f64);
  Tensor tg = Tensor::full({2, 2}, 0.5, DType::f64);
  EXPECT_NEAR(cross_entropy_soft(lg, tg).item(), 0.5 * std::log(16.0 / 3.0), 1e-15);
  EXPECT_NEAR(cross_entropy_soft(lg, tg, 1, Reduction::sum).item(), std::log(16.0 / 3.0), 1e-15);
  EXPECT_EQ(cross_entropy_soft(lg, tg, 1, Reduction::none).shape(), (Shape{2}));
}

TEST(ElementwiseForward, reductions_hand_computed) {
  Tensor x = Tensor::from_vector({1, 2, 3, 4, 5, 6}, {2, 3}, DType::f64);
  EXPECT_EQ(sum(x).item(), 21.0);
  EXPECT_EQ(sum(x, {0}).to_vector(), (std::vector<double>{5, 7, 9}));
  EXPECT_EQ(mean(x, {1}).to_vector(), (std::vector<double>{2, 5}));
  EXPECT_EQ(max(x, 1).to_vector(), (std::vector<double>{3, 6}));
  EXPECT_EQ(argmax(x, 0).to_vector(), (std::vector<double>{1, 1, 1}));
  // Non-block dims {0, 2} of (2, 2, 2): the permuted-copy path.
  Tensor y = Tensor::from_vector({1, 2, 3, 4, 5, 6, 7, 8}, {2, 2, 2}, DType::f32);
  EXPECT_EQ(sum(y, {0, 2}).to_vector(), (std::vector<double>{1 + 2 + 5 + 6, 3 + 4 + 7 + 8}));
  // 3e6 copies of 0.1f: the exact sum is 300000.0045; a running float sum
  // drifts by ~1%, the double accumulator lands on the nearest float (300000).
  Tensor tenth = Tensor::full({3000000}, 0.1, DType::f32);
  EXPECT_EQ(sum(tenth).dtype(), DType::f32);
  EXPECT_EQ(sum(tenth).item(), 300000.0);
  EXPECT_EQ(mean(tenth).item(), static_cast<double>(0.1f));
  EXPECT_EQ(sum(reshape(tenth, {3, 1000000}), {1}).to_vector(), (std::vector<double>{100000, 100000, 100000}));
}

// The float32 hot path over a long array (vectorised loops, several
// parallel_for blocks) against a long double reference.
TEST(ElementwiseForward, float32_activations_long_array) {
  const int64_t n = 300000;
  std::vector<double> v(n);
  for (int64_t i = 0; i < n; ++i) v[i] = -104.0 + 194.0 * static_cast<double>(i) / static_cast<double>(n - 1);
  Tensor x = Tensor::from_vector(v, {n}, DType::f32);
  const std::vector<double> xs = x.to_vector();  // the float values
  const std::vector<double> s = sigmoid(x).to_vector(), si = silu(x).to_vector();
  double worst = 0.0;
  for (int64_t i = 0; i < n; ++i) {
    const long double xl = xs[i];
    const long double sl = 1.0L / (1.0L + std::exp(-xl));
    const double want_s = static_cast<float>(sl), want_si = static_cast<float>(xl * sl);
    if (std::abs(want_s) >= 1.18e-38) {  // normal float results: relative error
      const double e = std::max(std::abs(s[i] - want_s) / want_s, std::abs(si[i] - want_si) / std::abs(want_si));
      worst = std::max(worst, e);
      ASSERT_LE(e, 1e-6) << "x = " << xs[i] << ": sigmoid " << s[i] << " vs " << want_s << ", silu " << si[i]
                         << " vs " << want_si;
    } else {  // denormal results carry absolute precision only: within 2 denormal steps
      ASSERT_LE(std::abs(s[i] - want_s), 2 * 1.401298464324817e-45) << "x = " << xs[i];
    }
  }
  std::printf("[forward] float32 sigmoid/silu over [-104, 90]: worst rel err %.2e\n", worst);
}

}  // namespace
}  // namespace auxft
