// GEMM backend: Eigen::Map views + our own thread split (see gemm.h).
#include "core/kernels/gemm.h"

#include "core/kernels/gemm_f32_avx512.h"
#include "core/kernels/parallel_team.h"

#include <omp.h>

#include <algorithm>
#include <type_traits>

// GCC 12's AVX-512 intrinsics headers trip -Wmaybe-uninitialized inside
// Eigen's packet code (a false positive in the headers, not here); keep it
// from failing -Werror builds.
#pragma GCC diagnostic push
#if !defined(__clang__)  // a gcc-only warning group: clang would warn that it is unknown
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <Eigen/Core>

namespace auxft {

namespace {

template <typename T>
using RowMat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <typename T>
using ConstMap = Eigen::Map<const RowMat<T>, Eigen::Unaligned, Eigen::OuterStride<>>;
template <typename T>
using MutMap = Eigen::Map<RowMat<T>, Eigen::Unaligned, Eigen::OuterStride<>>;

// C = alpha * a * b + beta * C for Eigen expressions a (M x K), b (K x N).
// a and b are Maps or their .transpose(): Eigen's blas_traits see through
// both (and through the scalar factor), so this is one call of its blocked
// GEMM on the raw pointers, with no temporary.
template <typename T, typename EA, typename EB>
void eigen_product(const EA& a, const EB& b, T alpha, T beta, MutMap<T>& c) {
  if (beta == T(0)) {
    c.noalias() = alpha * a * b;  // Eigen zero-fills c first: never reads it
  } else {
    if (beta != T(1)) c *= beta;
    c.noalias() += alpha * a * b;
  }
}

// One product on the calling thread. Eigen's parallelizer stays off: either
// we are inside an OpenMP team of > 1 threads (Eigen checks
// omp_get_num_threads() > 1), or the caller made sure the product is below
// Eigen's own threading threshold (M*N*K < 2 * 50000).
template <typename T>
void gemm_block(bool ta, bool tb, int64_t M, int64_t N, int64_t K, T alpha, const T* A, int64_t lda,
                const T* B, int64_t ldb, T beta, T* C, int64_t ldc) {
  MutMap<T> c(C, M, N, Eigen::OuterStride<>(ldc));
  if (K == 0) {
    if (beta == T(0)) c.setZero();
    else c *= beta;
    return;
  }
  // A stored M x K (or K x M when transposed), B stored K x N (or N x K).
  ConstMap<T> a(A, ta ? K : M, ta ? M : K, Eigen::OuterStride<>(lda));
  ConstMap<T> b(B, tb ? N : K, tb ? K : N, Eigen::OuterStride<>(ldb));
  if (!ta && !tb) eigen_product(a, b, alpha, beta, c);
  else if (!ta && tb) eigen_product(a, b.transpose(), alpha, beta, c);
  else if (ta && !tb) eigen_product(a.transpose(), b, alpha, beta, c);
  else eigen_product(a.transpose(), b.transpose(), alpha, beta, c);
}

// Block boundary t of nt over [0, n): multiples of 16 (a full AVX-512 float
// vector, and a multiple of Eigen's register-block widths and of our kMR)
// when n allows.
int64_t split_point(int64_t n, int64_t t, int64_t nt) {
  if (t >= nt) return n;
  const int64_t p = n * t / nt;
  return n >= 32 * nt ? p / 16 * 16 : p;
}

// Longest block of split_point(n, ., nt), rounded up to the tile width w:
// the padded extent the busiest thread computes.
int64_t padded_block(int64_t n, int64_t nt, int64_t w) {
  int64_t longest = 0;
  for (int64_t t = 0; t < nt; ++t) longest = std::max(longest, split_point(n, t + 1, nt) - split_point(n, t, nt));
  return (longest + w - 1) / w * w;
}

// Splits C into one block of columns (or of rows) per thread and runs
// block(ta, tb, M', N', K, ...) on each: the thread rule of gemm.h.
template <typename T, typename Block>
void gemm_split(const Block& block, bool ta, bool tb, int64_t M, int64_t N, int64_t K, T alpha, const T* A,
                int64_t lda, const T* B, int64_t ldb, T beta, T* C, int64_t ldc) {
  if (M <= 0 || N <= 0) return;
  const int threads = omp_in_parallel() ? 1 : omp_get_max_threads();
  // Below Eigen's threading threshold (and ours): one thread does it all.
  const double work = static_cast<double>(M) * static_cast<double>(N) * static_cast<double>(K);
  if (threads <= 1 || work < 100000.0 || std::max(M, N) < 2) {
    block(ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
    return;
  }
  // Split the side that leaves the busiest thread the fewest padded
  // register tiles (kMR x kNR; ties: the longer side). Each block re-packs
  // the shared operand, which costs O(K * short side) against the block's
  // O(K * short side * long side / threads) multiply-adds.
  const int64_t nt_cols = std::min<int64_t>(threads, N), nt_rows = std::min<int64_t>(threads, M);
  const double cost_cols = static_cast<double>((M + kGemmF32MR - 1) / kGemmF32MR * kGemmF32MR) *
                           static_cast<double>(padded_block(N, nt_cols, kGemmF32NR));
  const double cost_rows = static_cast<double>(padded_block(M, nt_rows, kGemmF32MR)) *
                           static_cast<double>((N + kGemmF32NR - 1) / kGemmF32NR * kGemmF32NR);
  const bool split_cols = cost_cols != cost_rows ? cost_cols < cost_rows : N >= M;
  const int64_t len = split_cols ? N : M;
  const int64_t nt = split_cols ? nt_cols : nt_rows;
  // The blocks allocate (pack buffers, Eigen's blocking): parallel_team forwards a bad_alloc.
  parallel_team(static_cast<int>(nt), [&](int64_t t, int64_t n_team) {
    const int64_t lo = split_point(len, t, n_team), hi = split_point(len, t + 1, n_team);
    if (hi <= lo) return;
    if (split_cols) {
      // Columns [lo, hi) of op(B) and C.
      const T* b = tb ? B + lo * ldb : B + lo;
      block(ta, tb, M, hi - lo, K, alpha, A, lda, b, ldb, beta, C + lo, ldc);
    } else {
      // Rows [lo, hi) of op(A) and C.
      const T* a = ta ? A + lo : A + lo * lda;
      block(ta, tb, hi - lo, N, K, alpha, a, lda, B, ldb, beta, C + lo * ldc, ldc);
    }
  });
}

// automatic: our kernel, except for products with K <= 32 and M <= 16 (the
// stem's 16 x 112896 x 27): memory-bound on C's stores, where Eigen measured
// 5-20 % faster (1 and 2 threads; docs/performance.md). Everywhere else
// (conv, dW, dx and DINOv2 shapes) ours measured 1.1-2x Eigen's speed.
bool use_avx512(GemmF32Kernel kernel, int64_t M, int64_t K) {
  if (!kHaveGemmF32Avx512 || kernel == GemmF32Kernel::eigen) return false;
  if (kernel == GemmF32Kernel::avx512) return true;
  return !(K <= 32 && M <= 16);
}

}  // namespace

void gemm_f32_using(GemmF32Kernel kernel, bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha,
                    const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  if (use_avx512(kernel, M, K)) gemm_split(gemm_f32_avx512, ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
  else gemm_split(gemm_block<float>, ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

template <typename T>
void gemm(bool ta, bool tb, int64_t M, int64_t N, int64_t K, T alpha, const T* A, int64_t lda, const T* B,
          int64_t ldb, T beta, T* C, int64_t ldc) {
  if constexpr (std::is_same_v<T, float>)
    gemm_f32_using(GemmF32Kernel::automatic, ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
  else
    gemm_split(gemm_block<T>, ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

GemmF32Kernel gemm_f32_automatic_kernel(int64_t M, int64_t K) {
  return use_avx512(GemmF32Kernel::automatic, M, K) ? GemmF32Kernel::avx512 : GemmF32Kernel::eigen;
}

const char* gemm_f32_kernel_name(bool, bool, int64_t M, int64_t, int64_t K) {
  return use_avx512(GemmF32Kernel::automatic, M, K) ? "AVX-512" : "Eigen";
}

const char* gemm_backend_name() {
#define AUXFT_STR2(x) #x
#define AUXFT_STR(x) AUXFT_STR2(x)
  static const char* const name =
      kHaveGemmF32Avx512
          ? "float: own AVX-512 8x48 kernel; double: Eigen " AUXFT_STR(EIGEN_WORLD_VERSION) "." AUXFT_STR(
                EIGEN_MAJOR_VERSION) "." AUXFT_STR(EIGEN_MINOR_VERSION) " (own per-thread split of C)"
          : "Eigen " AUXFT_STR(EIGEN_WORLD_VERSION) "." AUXFT_STR(EIGEN_MAJOR_VERSION) "." AUXFT_STR(
                EIGEN_MINOR_VERSION) " (Map views, own per-thread split of C)";
  return name;
#undef AUXFT_STR
#undef AUXFT_STR2
}

// Reference: plain loops, double accumulation. Slow on purpose; tests only.
template <typename T>
void gemm_naive(bool ta, bool tb, int64_t M, int64_t N, int64_t K, T alpha, const T* A, int64_t lda,
                const T* B, int64_t ldb, T beta, T* C, int64_t ldc) {
  for (int64_t i = 0; i < M; ++i)
    for (int64_t j = 0; j < N; ++j) {
      double acc = 0.0;
      for (int64_t k = 0; k < K; ++k) {
        const double a = ta ? A[k * lda + i] : A[i * lda + k];
        const double b = tb ? B[j * ldb + k] : B[k * ldb + j];
        acc += a * b;
      }
      T& c = C[i * ldc + j];
      c = static_cast<T>(alpha * acc + (beta == T(0) ? 0.0 : static_cast<double>(beta) * c));
    }
}

#define AUXFT_GEMM_INSTANTIATE(T)                                                                 \
  template void gemm<T>(bool, bool, int64_t, int64_t, int64_t, T, const T*, int64_t, const T*,    \
                        int64_t, T, T*, int64_t);                                                 \
  template void gemm_naive<T>(bool, bool, int64_t, int64_t, int64_t, T, const T*, int64_t,        \
                              const T*, int64_t, T, T*, int64_t);
AUXFT_GEMM_INSTANTIATE(float)
AUXFT_GEMM_INSTANTIATE(double)
#undef AUXFT_GEMM_INSTANTIATE

}  // namespace auxft

#pragma GCC diagnostic pop
