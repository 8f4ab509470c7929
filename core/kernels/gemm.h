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
// Backend: Eigen 3.4's blocked GEMM through Eigen::Map views of the buffers
// (no copies into Eigen types). Measured against OpenBLAS (Haswell kernels,
// OPENBLAS_CORETYPE) on this machine's Zen 5 cores, Eigen with -march=native
// is faster at 1 thread (~125 vs ~95 GFLOP/s sgemm 1024^3) and, with the
// splitting below, at 2 threads (236 vs 180) and on every conv GEMM shape
// measured; see docs/performance.md.
//
// Threading: outside an OpenMP parallel region and when the product is big
// enough, gemm() splits C into one block of columns (or of rows, when C is
// tall) per thread and runs Eigen's single-threaded kernel on each block.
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

// "Eigen 3.4.0, own thread split": for benchmark and log headers.
const char* gemm_backend_name();

// Naive triple loop with the same contract: the reference for tests.
// Accumulates in double.
template <typename T>
void gemm_naive(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, T alpha, const T* A,
                int64_t lda, const T* B, int64_t ldb, T beta, T* C, int64_t ldc);

}  // namespace auxft
