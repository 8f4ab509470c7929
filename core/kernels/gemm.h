// GEMM over raw row-major buffers: C = alpha * op(A) * op(B) + beta * C.
//
// All matrices are row-major with a leading dimension (elements between the
// starts of two consecutive rows), as in CBLAS with CblasRowMajor:
//   op(A) is M x K. trans_a == false: A is stored M x K, lda >= K.
//                   trans_a == true:  A is stored K x M, lda >= M.
//   op(B) is K x N. trans_b == false: B is stored K x N, ldb >= N.
//                   trans_b == true:  B is stored N x K, ldb >= K.
//   C is M x N, ldc >= N.
// beta == 0 overwrites C without reading it (C may hold NaN garbage).
// K == 0 gives C = beta * C.
//
// Backend: float runs our own AVX-512 kernel (gemm_f32_avx512.h: packed
// panels, 8 x 48 register tile) where the build has AVX-512F, 1.2-1.8x
// Eigen's speed on the conv and DINOv2 shapes; double (the gradchecks) and
// builds without AVX-512 run Eigen 3.4's blocked GEMM through Eigen::Map
// views of the buffers (no copies into Eigen types). Eigen with
// -march=native beat OpenBLAS pinned to its Haswell kernels on every shape
// measured (~125 vs ~95 GFLOP/s sgemm 1024^3 on 1 thread); see
// docs/performance.md.
//
// Threading: outside an OpenMP parallel region and when the product is big
// enough, gemm() splits C into one block of columns or of rows per thread
// (whichever leaves the busiest thread fewer padded 8 x 48 tiles) and runs
// the single-threaded kernel on each block; each block packs its own panels.
// Eigen's own threading is never used: its split of small-M / large-N
// products was measured to be poor (64x7056x128 on 2 threads: 124 GFLOP/s
// against 199 with this split; table in docs/performance.md).
// Inside a parallel region (e.g. a parallel_for over images) it runs serially
// on the calling thread, so threads never nest. Every element of C is reduced
// over K in the same order whatever the split: results are deterministic.
#pragma once

#include <cstdint>

namespace auxft {

template <typename T>
void gemm(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, T alpha, const T* A,
          int64_t lda, const T* B, int64_t ldb, T beta, T* C, int64_t ldc);

// The single-thread kernel under gemm<float>'s thread split. automatic is
// what gemm<float> uses (see gemm.cpp for the measured rule); eigen and
// avx512 force one, for benches and tests (avx512 runs Eigen on a build
// without AVX-512).
enum class GemmF32Kernel { automatic, eigen, avx512 };
void gemm_f32_using(GemmF32Kernel kernel, bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K,
                    float alpha, const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                    int64_t ldc);

// The kernel (eigen or avx512) that automatic picks for an M x K times K x N
// product; callers that split one product into blocks of their own pass it to
// gemm_f32_using so every block rounds alike (conv2d's dW).
GemmF32Kernel gemm_f32_automatic_kernel(int64_t M, int64_t K);

// "AVX-512" or "Eigen": the kernel automatic picks for this product.
const char* gemm_f32_kernel_name(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K);

// "Eigen 3.4.0, own thread split": for benchmark and log headers.
const char* gemm_backend_name();

// Naive triple loop with the same contract: the reference for tests.
// Accumulates in double.
template <typename T>
void gemm_naive(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, T alpha, const T* A,
                int64_t lda, const T* B, int64_t ldb, T beta, T* C, int64_t ldc);

}  // namespace auxft
