// Forward values of conv2d, max_pool2d, matmul and upsample_nearest2d:
// hand-computed cases, torch 1.13 references (tests/ops/ref/conv_ref.py),
// and the GEMM backend against the naive reference GEMM.
//
// Error measure for the torch comparisons: max_i |ours_i - torch_i| divided
// by max_i |torch_i| over each output tensor (normwise relative error). A
// GEMM-like sum of K terms can cancel to ~0 at some elements, so a per-
// element relative error measures the cancellation, not the kernel.
// Tolerances: float64 1e-12, float32 (inputs rounded to float32, compared
// with the float64 reference) 1e-5.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>

#include "core/autograd/grad_mode.h"
#include "core/kernels/gemm.h"
#include "core/kernels/gemm_row_pointers.h"
#include "core/npy.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "tests/support/reference.h"

namespace auxft {
namespace {

// ---- hand-computed -------------------------------------------------------------

TEST(Conv2dForward, hand_computed) {
  // x = [[1,2,3],[4,5,6],[7,8,9]]; w0 = [[1,0],[0,-1]] (x[i][j] - x[i+1][j+1]),
  // w1 = all ones (2x2 window sum); bias [0.5, -1].
  Tensor x = Tensor::from_vector({1, 2, 3, 4, 5, 6, 7, 8, 9}, {1, 1, 3, 3}, DType::f64);
  Tensor w = Tensor::from_vector({1, 0, 0, -1, 1, 1, 1, 1}, {2, 1, 2, 2}, DType::f64);
  Tensor b = Tensor::from_vector({0.5, -1}, {2}, DType::f64);
  EXPECT_EQ(conv2d(x, w, b).to_vector(), (std::vector<double>{-3.5, -3.5, -3.5, -3.5, 11, 15, 23, 27}));
  // Stride 2, padding 1: windows start at (-1,-1), (-1,1), (1,-1), (1,1).
  Conv2dParams p;
  p.stride = {2, 2};
  p.padding = {1, 1};
  EXPECT_EQ(conv2d(x, w, b, p).to_vector(), (std::vector<double>{-0.5, -2.5, -6.5, -3.5, 0, 4, 10, 27}));
  // Without bias, float32.
  EXPECT_EQ(conv2d(x.to(DType::f32), w.to(DType::f32), Tensor(), p).to_vector(),
            (std::vector<double>{-1, -3, -7, -4, 1, 5, 11, 28}));
}

TEST(Conv2dForward, permuted_input_equals_contiguous) {
  Generator gen(3);
  Tensor nhwc = Tensor::randn({2, 9, 8, 5}, gen);
  Tensor x = permute(nhwc, {0, 3, 1, 2});
  ASSERT_FALSE(x.is_contiguous());
  Tensor w = Tensor::randn({6, 5, 3, 3}, gen), b = Tensor::randn({6}, gen);
  Conv2dParams p;
  p.padding = {1, 1};
  EXPECT_EQ(conv2d(x, w, b, p).to_vector(), conv2d(x.contiguous_copy(), w, b, p).to_vector());
}

// ---- GEMM backend vs naive -------------------------------------------------------

template <typename T>
void check_gemm(bool ta, bool tb, int64_t M, int64_t N, int64_t K, T alpha, T beta, int64_t pad, double tol) {
  Generator gen(M * 1000 + N * 10 + K);
  // Stored shapes with padded leading dims (lda etc. > the logical width).
  const int64_t ar = ta ? K : M, ac = ta ? M : K, br = tb ? N : K, bc = tb ? K : N;
  const int64_t lda = ac + pad, ldb = bc + pad, ldc = N + pad;
  std::vector<T> A(ar * lda), B(br * ldb), C0(M * ldc);
  for (auto& v : A) v = static_cast<T>(gen.normal());
  for (auto& v : B) v = static_cast<T>(gen.normal());
  for (auto& v : C0) v = static_cast<T>(gen.normal());
  std::vector<T> C = C0, R = C0;
  if (beta == T(0)) std::fill(C.begin(), C.end(), std::numeric_limits<T>::quiet_NaN());  // must not be read
  gemm<T>(ta, tb, M, N, K, alpha, A.data(), lda, B.data(), ldb, beta, C.data(), ldc);
  gemm_naive<T>(ta, tb, M, N, K, alpha, A.data(), lda, B.data(), ldb, beta, R.data(), ldc);
  double scale = 1e-300, err = 0;
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = 0; j < N; ++j) {
      scale = std::max(scale, std::abs(static_cast<double>(R[i * ldc + j])));
      err = std::max(err, std::abs(static_cast<double>(C[i * ldc + j]) - R[i * ldc + j]));
    }
  EXPECT_LE(err, tol * scale) << "ta " << ta << " tb " << tb << " M " << M << " N " << N << " K " << K
                              << " alpha " << alpha << " beta " << beta;
  // Padding columns of C are never touched.
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = N; j < ldc; ++j) {
      if (beta == T(0)) ASSERT_TRUE(std::isnan(C[i * ldc + j]));
      else ASSERT_EQ(C[i * ldc + j], C0[i * ldc + j]);
    }
}

TEST(Gemm, matches_naive_all_transposes_odd_sizes) {
  // Odd sizes, degenerate ones, and ones above the threading threshold
  // (M*N*K >= 1e5: one block per thread, split along N or M).
  const int64_t sizes[][3] = {{1, 1, 1}, {7, 13, 5}, {33, 17, 65}, {1, 50, 3}, {45, 1, 9}, {3, 4, 0},
                              {100, 130, 70}, {257, 31, 47}, {19, 611, 23}};
  for (bool ta : {false, true})
    for (bool tb : {false, true})
      for (auto& s : sizes) {
        check_gemm<double>(ta, tb, s[0], s[1], s[2], 1.0, 0.0, 0, 1e-13);
        check_gemm<double>(ta, tb, s[0], s[1], s[2], -0.5, 1.0, 3, 1e-13);
        check_gemm<double>(ta, tb, s[0], s[1], s[2], 2.0, 0.25, 1, 1e-13);
        check_gemm<float>(ta, tb, s[0], s[1], s[2], 1.0f, 0.0f, 2, 1e-5);
        check_gemm<float>(ta, tb, s[0], s[1], s[2], 1.5f, 1.0f, 0, 1e-5);
      }
}

// ---- row-pointer GEMM (the direct conv's kernel) vs naive ------------------------------

// B's rows are handed over as pointers into one buffer at scattered offsets
// (as the direct conv does), each readable to the padded width; C has a
// padded leading dimension whose extra columns must stay untouched; with
// accumulate, C's previous values are added (the direct input gradient).
template <typename T>
void check_gemm_row_pointers(int64_t M, int64_t N, int64_t K, bool bias, bool accumulate, double tol) {
  Generator gen(M * 10000 + N * 100 + K);
  const int64_t padded = gemm_row_pointers_padded<T>(N), ldc = N + 5;
  std::vector<T> A(M * K), Bbuf((K + 1) * (padded + 7)), b(M), C(M * ldc, T(-7)), Bdense(K * N), R(M * N);
  std::vector<T> C0(M * ldc);  // accumulate: what C held before
  for (int64_t i = 0; i < M * ldc; ++i) C0[i] = C[i] = accumulate ? static_cast<T>(gen.normal()) : T(-7);
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = N; j < ldc; ++j) C0[i * ldc + j] = C[i * ldc + j] = T(-7);
  for (auto& v : A) v = static_cast<T>(gen.normal());
  for (auto& v : Bbuf) v = static_cast<T>(gen.normal());
  for (auto& v : b) v = static_cast<T>(gen.normal());
  std::vector<const T*> rows(K);
  for (int64_t k = 0; k < K; ++k) {
    rows[k] = Bbuf.data() + ((k * 5) % (K + 1)) * (padded + 7) + (k % 7);  // scattered, unaligned
    for (int64_t j = 0; j < N; ++j) Bdense[k * N + j] = rows[k][j];
  }
  gemm_row_pointers<T>(M, N, K, A.data(), K, rows.data(), bias ? b.data() : nullptr, C.data(), ldc, accumulate);
  gemm_naive<T>(false, false, M, N, K, T(1), A.data(), K, Bdense.data(), N, T(0), R.data(), N);
  double scale = 1e-300, err = 0;
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = 0; j < N; ++j) {
      const double ref = static_cast<double>(R[i * N + j]) + (bias ? static_cast<double>(b[i]) : 0.0) +
                         (accumulate ? static_cast<double>(C0[i * ldc + j]) : 0.0);
      scale = std::max(scale, std::abs(ref));
      err = std::max(err, std::abs(static_cast<double>(C[i * ldc + j]) - ref));
    }
  EXPECT_LE(err, tol * scale) << "M " << M << " N " << N << " K " << K << " bias " << bias << " accumulate "
                              << accumulate;
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = N; j < ldc; ++j) ASSERT_EQ(C[i * ldc + j], T(-7)) << "wrote past column N at " << i << "," << j;
}

TEST(GemmRowPointers, matches_naive_odd_sizes) {
  // Rows: 1..17 (every tail of the 8-row blocks); columns: one step (32
  // floats / 16 doubles) and either side of it; K: 1 to 600.
  for (int64_t M : {1, 2, 3, 5, 7, 8, 9, 13, 16, 17})
    for (int64_t N : {1, 15, 16, 17, 31, 32, 33, 100})
      for (int64_t K : {1, 6, 27, 145, 600}) {
        check_gemm_row_pointers<double>(M, N, K, (M + N) % 2 == 0, K % 2 == 0, 1e-13);
        check_gemm_row_pointers<float>(M, N, K, (M + N + K) % 2 == 1, K % 2 == 1, 1e-5);
      }
}

// ---- torch references ------------------------------------------------------------

struct RefErrors {
  double worst64 = 0, worst32 = 0;
  int cases = 0;
};

// Normwise relative error of y against ref (see the file comment).
double normwise_error(const Tensor& y, const Tensor& ref) {
  const std::vector<double> a = y.to_vector(), r = ref.to_vector();
  double scale = 0, err = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    scale = std::max(scale, std::abs(r[i]));
    err = std::max(err, std::abs(a[i] - r[i]));
    if (std::isnan(a[i])) err = INFINITY;
  }
  return scale == 0 ? err : err / scale;
}

// Runs op on the float64 inputs and on their float32 roundings.
void compare(RefErrors& e, const std::string& name, const std::vector<Tensor>& in, const Tensor& ref,
             const std::function<Tensor(const std::vector<Tensor>&)>& op) {
  for (DType dt : {DType::f64, DType::f32}) {
    std::vector<Tensor> xs;
    for (const Tensor& t : in) xs.push_back(t.defined() ? t.to(dt) : t);
    const Tensor y = op(xs);
    ASSERT_EQ(y.shape(), ref.shape()) << name;
    ASSERT_EQ(y.dtype(), dt) << name;
    const double err = normwise_error(y, ref);
    const double tol = dt == DType::f64 ? 1e-12 : 1e-5;
    EXPECT_LE(err, tol) << name << " (" << dtype_name(dt) << ")";
    double& worst = dt == DType::f64 ? e.worst64 : e.worst32;
    worst = std::max(worst, err);
  }
  ++e.cases;
}

class TorchReference : public ::testing::Test {
 protected:
  // The reference outputs, cached in the build tree (tests/support/reference.h);
  // a failing script fails every test below with its command.
  static void SetUpTestSuite() {
    try {
      dir_ = testing::reference_dir("tests/ops/ref/conv_ref.py");
    } catch (const std::exception& e) {
      error_ = e.what();
    }
  }
  // Manifest lines of one kind, split into name and integers.
  static std::vector<std::pair<std::string, std::vector<int64_t>>> cases(const std::string& kind) {
    std::vector<std::pair<std::string, std::vector<int64_t>>> out;
    std::ifstream f(dir_ + "/cases.txt");
    std::string line;
    while (std::getline(f, line)) {
      std::istringstream in(line);
      std::string k, name;
      in >> k >> name;
      if (k != kind) continue;
      std::vector<int64_t> v;
      for (int64_t x; in >> x;) v.push_back(x);
      out.emplace_back(name, v);
    }
    return out;
  }
  static Tensor load(const std::string& name, const char* what) {
    return load_npy(dir_ + "/" + name + "_" + what + ".npy");
  }
  static std::string dir_, error_;
};
std::string TorchReference::dir_, TorchReference::error_;

TEST_F(TorchReference, conv2d) {
  ASSERT_TRUE(error_.empty()) << error_;
  RefErrors e;
  for (const auto& [name, v] : cases("conv")) {
    ASSERT_EQ(v.size(), 12u) << name;
    Conv2dParams p;
    p.stride = {v[7], v[8]};
    p.padding = {v[9], v[10]};
    const bool bias = v[11] != 0;
    compare(e, "conv2d " + name, {load(name, "x"), load(name, "w"), bias ? load(name, "b") : Tensor()},
            load(name, "y"), [p](const std::vector<Tensor>& t) { return conv2d(t[0], t[1], t[2], p); });
  }
  EXPECT_GE(e.cases, 15);
  std::printf("[forward] conv2d: %d cases vs torch, worst normwise rel err float64 %.2e, float32 %.2e\n", e.cases,
              e.worst64, e.worst32);
}

Pool2dParams pool_params(const std::vector<int64_t>& v) {
  Pool2dParams p;
  p.kernel = {v[4], v[5]};
  p.stride = {v[6], v[7]};
  p.padding = {v[8], v[9]};
  return p;
}

TEST_F(TorchReference, max_pool2d) {
  ASSERT_TRUE(error_.empty()) << error_;
  RefErrors e;
  for (const auto& [name, v] : cases("pool")) {
    const Pool2dParams p = pool_params(v);
    compare(e, "max_pool2d " + name, {load(name, "x")}, load(name, "y"),
            [p](const std::vector<Tensor>& t) { return max_pool2d(t[0], p); });
  }
  EXPECT_GE(e.cases, 4);
  std::printf("[forward] max_pool2d: %d cases vs torch, worst rel err float64 %.2e, float32 %.2e\n", e.cases,
              e.worst64, e.worst32);
}

// Inputs full of ties (and windows of only -inf): the gradient must go where
// torch sends it (the first maximum of each window; the first in-image tap
// of an all -inf window), exactly.
TEST_F(TorchReference, max_pool2d_tie_gradient) {
  ASSERT_TRUE(error_.empty()) << error_;
  int n = 0;
  for (const auto& [name, v] : cases("pooltie")) {
    for (DType dt : {DType::f64, DType::f32}) {
      Tensor x = load(name, "x").to(dt).requires_grad_();
      max_pool2d(x, pool_params(v)).backward(load(name, "g").to(dt));
      const std::vector<double> got = x.grad().to(DType::f64).to_vector(), want = load(name, "dx").to_vector();
      ASSERT_EQ(got.size(), want.size());
      for (size_t i = 0; i < got.size(); ++i)
        ASSERT_NEAR(got[i], want[i], dt == DType::f64 ? 1e-12 : 1e-5) << name << " [" << i << "]";
    }
    ++n;
  }
  EXPECT_GE(n, 7);
}

TEST_F(TorchReference, matmul) {
  ASSERT_TRUE(error_.empty()) << error_;
  RefErrors e;
  for (const auto& [name, v] : cases("matmul")) {
    compare(e, "matmul " + name, {load(name, "a"), load(name, "b")}, load(name, "y"),
            [](const std::vector<Tensor>& t) { return matmul(t[0], t[1]); });
  }
  EXPECT_GE(e.cases, 5);
  std::printf("[forward] matmul: %d cases vs torch, worst normwise rel err float64 %.2e, float32 %.2e\n", e.cases,
              e.worst64, e.worst32);
}

TEST_F(TorchReference, upsample_nearest2d) {
  ASSERT_TRUE(error_.empty()) << error_;
  RefErrors e;
  for (const auto& [name, v] : cases("upsample")) {
    const int64_t s = v[4];
    compare(e, "upsample " + name, {load(name, "x")}, load(name, "y"),
            [s](const std::vector<Tensor>& t) { return upsample_nearest2d(t[0], s); });
  }
  EXPECT_GE(e.cases, 2);
}

}  // namespace
}  // namespace auxft
