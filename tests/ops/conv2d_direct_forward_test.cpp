// The direct convolution's kernel (core/kernels/gemm_row_pointers.h) and the
// direct conv paths (core/ops/conv2d_direct.cpp) against independent scalar
// references:
// - the row-pointer GEMM bitwise against a scalar sum in the documented order
//   (bias, then C, then each block of 64 k summed by FMAs from 0), on every
//   width that exercises the 3/2/1-vector column steps; each B row is its own
//   allocation of exactly gemm_row_pointers_padded(N) elements, so a read past
//   the promised width is an ASan error;
// - conv2d forward, dx and dW against a naive float64 convolution on odd
//   shapes (odd C/OC/H/W, kernels 1/3/5, stride 1/2, padding 0/1/2, batch 3),
//   narrow and wide bands;
// - the forward, dx and dW, 1 against 2 threads, bitwise.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/kernels/gemm_row_pointers.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "core/tensor.h"

namespace auxft {
namespace {

// ---- row-pointer GEMM: bitwise against the blocked scalar order ------------------

template <typename T>
void check_blocked_order(int64_t M, int64_t N, int64_t K, bool bias, bool accumulate) {
  Generator gen(M * 7919 + N * 101 + K);
  const int64_t padded = gemm_row_pointers_padded<T>(N), ldc = N + 3;
  std::vector<std::vector<T>> Brows(static_cast<size_t>(K), std::vector<T>(static_cast<size_t>(padded)));
  std::vector<const T*> rows;
  for (auto& r : Brows) {
    for (auto& v : r) v = static_cast<T>(gen.normal());
    rows.push_back(r.data());
  }
  std::vector<T> A(M * K), b(M), C(M * ldc);
  for (auto& v : A) v = static_cast<T>(gen.normal());
  for (auto& v : b) v = static_cast<T>(gen.normal());
  for (auto& v : C) v = static_cast<T>(gen.normal());
  std::vector<T> expect = C;
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = 0; j < N; ++j) {
      T tot = bias ? b[i] : T(0);
      if (accumulate) tot += C[i * ldc + j];
      for (int64_t k0 = 0; k0 < K; k0 += 64) {
        T acc = 0;
        for (int64_t k = k0; k < std::min(K, k0 + 64); ++k) acc = std::fma(A[i * K + k], rows[k][j], acc);
        tot += acc;
      }
      expect[i * ldc + j] = tot;
    }
  gemm_row_pointers<T>(M, N, K, A.data(), K, rows.data(), bias ? b.data() : nullptr, C.data(), ldc, accumulate);
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = 0; j < ldc; ++j)  // columns >= N: untouched
      ASSERT_EQ(C[i * ldc + j], expect[i * ldc + j])
          << "M " << M << " N " << N << " K " << K << " at " << i << "," << j << " bias " << bias << " acc "
          << accumulate;
}

TEST(GemmRowPointers, bitwise_blocked_order_every_column_step) {
#ifndef __FMA__
  GTEST_SKIP() << "no FMA: the kernel's multiply-adds are not fused, the scalar order reference is";
#endif
  // Widths: 1-3 vectors and every split of a longer row into 3/2/1-vector
  // steps (floats: 16 lanes, doubles: 8); K across the 64-blocks.
  for (int64_t M : {1, 5, 8, 11, 17})
    for (int64_t N : {1, 16, 17, 21, 33, 42, 47, 48, 49, 64, 65, 84, 97, 130})
      for (int64_t K : {1, 27, 64, 65, 200}) {
        check_blocked_order<float>(M, N, K, (M + N) % 2 == 0, K % 2 == 1);
        check_blocked_order<double>(M, N, K, (M + K) % 2 == 1, N % 2 == 0);
      }
}

// ---- conv2d forward / dx / dW against a naive float64 convolution ----------------

struct Case {
  int64_t N, C, OC, H, W, K, S, P;
};

struct Naive {
  std::vector<double> y, dx, dw;
};

Naive naive_conv(const Case& c, const std::vector<double>& x, const std::vector<double>& w,
                 const std::vector<double>& dy) {
  const int64_t OH = (c.H + 2 * c.P - c.K) / c.S + 1, OW = (c.W + 2 * c.P - c.K) / c.S + 1;
  Naive r{std::vector<double>(c.N * c.OC * OH * OW), std::vector<double>(x.size()), std::vector<double>(w.size())};
  for (int64_t n = 0; n < c.N; ++n)
    for (int64_t o = 0; o < c.OC; ++o)
      for (int64_t oh = 0; oh < OH; ++oh)
        for (int64_t ow = 0; ow < OW; ++ow) {
          const int64_t yi = ((n * c.OC + o) * OH + oh) * OW + ow;
          for (int64_t ci = 0; ci < c.C; ++ci)
            for (int64_t kh = 0; kh < c.K; ++kh)
              for (int64_t kw = 0; kw < c.K; ++kw) {
                const int64_t ih = oh * c.S - c.P + kh, iw = ow * c.S - c.P + kw;
                if (ih < 0 || ih >= c.H || iw < 0 || iw >= c.W) continue;
                const int64_t xi = ((n * c.C + ci) * c.H + ih) * c.W + iw, wi = ((o * c.C + ci) * c.K + kh) * c.K + kw;
                r.y[yi] += x[xi] * w[wi];
                r.dx[xi] += dy[yi] * w[wi];
                r.dw[wi] += dy[yi] * x[xi];
              }
        }
  return r;
}

// max |a - ref| / max |ref|
double normwise(const std::vector<double>& a, const std::vector<double>& ref) {
  double err = 0, scale = 1e-300;
  for (size_t i = 0; i < ref.size(); ++i) {
    err = std::max(err, std::abs(a[i] - ref[i]));
    scale = std::max(scale, std::abs(ref[i]));
  }
  return a.size() == ref.size() ? err / scale : INFINITY;
}

struct Ours {
  std::vector<double> y, dx, dw;
};

Ours our_conv(const Case& c, const Tensor& x0, const Tensor& w0, const Tensor& dy0, DType dt) {
  Tensor x = x0.to(dt), w = w0.to(dt), dy = dy0.to(dt);
  x.requires_grad_(true);
  w.requires_grad_(true);
  Conv2dParams p;
  p.stride = {c.S, c.S};
  p.padding = {c.P, c.P};
  Tensor y = conv2d(x, w, Tensor(), p);
  y.backward(dy);
  return {y.to_vector(), x.grad().to_vector(), w.grad().to_vector()};
}

const Case kOddCases[] = {
    {3, 5, 7, 9, 11, 3, 1, 1},   // odd everything, 3x3 s1 p1
    {3, 3, 9, 13, 11, 3, 2, 1},  // stride 2, odd input
    {3, 7, 5, 11, 9, 5, 1, 2},   // 5x5 p2
    {3, 4, 3, 10, 13, 5, 2, 2},  // 5x5 s2 p2
    {3, 6, 11, 9, 7, 3, 1, 0},   // no padding
    {3, 5, 3, 9, 9, 3, 2, 0},    // s2 p0
    {3, 9, 5, 7, 9, 1, 1, 0},    // 1x1 (GEMM path)
    {3, 5, 7, 9, 7, 1, 2, 1},    // 1x1 strided padded
    {3, 17, 19, 23, 45, 3, 1, 1},  // rows of 45: 3 float vectors, 6 double vectors
    {2, 3, 33, 37, 97, 3, 2, 1},   // 49-wide rows, 33 channels (8-row tails)
    {3, 10, 12, 21, 21, 3, 1, 1},  // rows of 21: wide bands (conv2d_direct.cpp), forward and dx
    {1, 19, 259, 9, 11, 1, 1, 0},  // 1x1, batch 1, >= 256 channels: output-channel blocks (conv2d.cpp)
};

TEST(Conv2dDirect, forward_dx_dw_match_naive_odd_shapes) {
  for (const Case& c : kOddCases) {
    Generator gen(c.C * 131 + c.OC * 17 + c.H + c.K);
    const int64_t OH = (c.H + 2 * c.P - c.K) / c.S + 1, OW = (c.W + 2 * c.P - c.K) / c.S + 1;
    Tensor x = Tensor::randn({c.N, c.C, c.H, c.W}, gen, DType::f64);
    Tensor w = Tensor::randn({c.OC, c.C, c.K, c.K}, gen, DType::f64);
    Tensor dy = Tensor::randn({c.N, c.OC, OH, OW}, gen, DType::f64);
    const Naive ref = naive_conv(c, x.to_vector(), w.to_vector(), dy.to_vector());
    const Ours o64 = our_conv(c, x, w, dy, DType::f64);
    // float32 inputs are exact float64 values rounded once; the reference stays float64.
    Tensor x32 = x.to(DType::f32).to(DType::f64), w32 = w.to(DType::f32).to(DType::f64);
    Tensor dy32 = dy.to(DType::f32).to(DType::f64);
    const Naive ref32 = naive_conv(c, x32.to_vector(), w32.to_vector(), dy32.to_vector());
    const Ours o32 = our_conv(c, x32, w32, dy32, DType::f32);
    const std::string what = "case N" + std::to_string(c.N) + " C" + std::to_string(c.C) + " OC" +
                             std::to_string(c.OC) + " " + std::to_string(c.H) + "x" + std::to_string(c.W) + " k" +
                             std::to_string(c.K) + " s" + std::to_string(c.S) + " p" + std::to_string(c.P);
    EXPECT_LE(normwise(o64.y, ref.y), 1e-13) << what;
    EXPECT_LE(normwise(o64.dx, ref.dx), 1e-13) << what;
    EXPECT_LE(normwise(o64.dw, ref.dw), 1e-13) << what;
    EXPECT_LE(normwise(o32.y, ref32.y), 1e-5) << what;
    EXPECT_LE(normwise(o32.dx, ref32.dx), 1e-5) << what;
    EXPECT_LE(normwise(o32.dw, ref32.dw), 1e-5) << what;
  }
}

TEST(Conv2dDirect, forward_and_dx_one_and_two_threads_bitwise) {
  const int before = num_threads();
  const Case cases[] = {{3, 16, 24, 41, 43, 3, 1, 1}, {3, 8, 16, 45, 47, 3, 2, 1}, {3, 16, 24, 21, 21, 3, 1, 1}};
  for (const Case& c : cases) {
    Generator gen(c.H);
    const int64_t OH = (c.H + 2 * c.P - c.K) / c.S + 1, OW = (c.W + 2 * c.P - c.K) / c.S + 1;
    Tensor x = Tensor::randn({c.N, c.C, c.H, c.W}, gen), w = Tensor::randn({c.OC, c.C, c.K, c.K}, gen);
    Tensor dy = Tensor::randn({c.N, c.OC, OH, OW}, gen);
    set_num_threads(1);
    const Ours one = our_conv(c, x, w, dy, DType::f32);
    set_num_threads(2);
    const Ours two = our_conv(c, x, w, dy, DType::f32);
    EXPECT_EQ(one.y, two.y) << "stride " << c.S;
    EXPECT_EQ(one.dx, two.dx) << "stride " << c.S;
    EXPECT_EQ(one.dw, two.dw) << "stride " << c.S;  // more cases: conv2d_dw_threads_forward_test.cpp
  }
  set_num_threads(before);
}

}  // namespace
}  // namespace auxft
