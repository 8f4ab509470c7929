// Our own single-precision GEMM for AVX-512 (BLIS-style): one call runs on
// the calling thread; gemm<float> (gemm.h) splits C across threads and calls
// this on each block.
//
// Same contract as gemm() in gemm.h (row-major, leading dimensions, op(A) is
// M x K, op(B) is K x N, beta == 0 never reads C, K == 0 gives C = beta * C).
//
// Method: op(B) is packed into panels of kNR = 48 columns and op(A) into
// panels of kMR = 8 rows, each k-major and zero-padded past the matrix edge,
// in a per-thread buffer that grows and is then reused (no allocation or page
// faults per call). An 8 x 48 register tile (24 zmm accumulators) broadcasts
// A and multiplies 3 vectors of B per k. K runs in blocks of at most kKC
// (fixed by K alone), each block's sum added to C: every element of C is
// reduced over K in the same order wherever it falls in the tiles and however
// C is split across threads, so results are bitwise deterministic.
// Tails are masked: nothing past the rows/columns of A, B or C is touched.
#pragma once

#include <cstdint>

namespace auxft {

#if defined(__AVX512F__)
inline constexpr bool kHaveGemmF32Avx512 = true;
#else
inline constexpr bool kHaveGemmF32Avx512 = false;
#endif

inline constexpr int64_t kGemmF32MR = 8;   // rows of the register tile
inline constexpr int64_t kGemmF32NR = 48;  // columns of the register tile
// Most K per block. Measured (1 thread, best of several CPU-time runs under
// load): 384 and 512 were level, 4-10 % above 256 and 128 on 1024^3 and the
// DINOv2 linears; equal on the conv shapes.
inline constexpr int64_t kGemmF32KC = 384;

// Serial; only callable when kHaveGemmF32Avx512 (otherwise it aborts).
void gemm_f32_avx512(bool trans_a, bool trans_b, int64_t M, int64_t N, int64_t K, float alpha,
                     const float* A, int64_t lda, const float* B, int64_t ldb, float beta, float* C,
                     int64_t ldc);

}  // namespace auxft
