// A GEMM whose B is given as row pointers and is read in place, unpacked:
// C = A B + bias (or C += A B + bias). The kernel of the direct convolution (core/ops/conv2d_direct.cpp),
// where each B row is a shifted row of the input instead of an im2col row.
//
// Why not the blocked GEMM (gemm.h) on an im2col matrix: im2col writes
// C*KH*KW values per output pixel and the blocked GEMM then packs them once
// more; for the RGB stem (K = 27, M = 16) those copies cost more than the
// multiply (34-38% of sgemm measured), and on every 3x3 YOLOv8n layer this
// kernel over shifted rows measured faster (docs/performance.md). It holds
// 8 rows x 2 vectors of C in 16 registers over a block of K (per k, 2 loads
// of B, 8 broadcasts of A, 16 FMAs), 8 x 3 in 24 for one step of a row with
// an odd number of vectors; the bias starts the running totals, so C is
// written exactly once.
//
// Layout (row-major, leading dimensions as in gemm.h):
//   A: M x K, lda >= K.  C: M x N, ldc >= N.
//   B: K x N as K row pointers, B[k][j].
//   bias: M values or null (then 0). accumulate == false: C is overwritten,
//   never read; true: C += A B + bias.
// Every B row must be readable up to column gemm_row_pointers_padded<T>(N) - 1
// (the caller pads its buffers): the last vector is loaded whole and only
// its first N columns are stored.
// Serial: callers parallelise over independent blocks of C.
// Portable: GCC vector extensions (64-byte vectors), AVX-512 under
// -march=native, narrower units elsewhere.
#pragma once

#include <cstdint>

namespace auxft {

// Columns of C per vector: one 64-byte vector (16 floats, 8 doubles); a row
// is covered by column steps of 1-3 whole vectors.
template <typename T>
constexpr int64_t gemm_row_pointers_step() {
  return static_cast<int64_t>(64 / sizeof(T));
}

// n rounded up to whole vectors: how far every B row is read.
template <typename T>
constexpr int64_t gemm_row_pointers_padded(int64_t n) {
  return (n + gemm_row_pointers_step<T>() - 1) / gemm_row_pointers_step<T>() * gemm_row_pointers_step<T>();
}

template <typename T>
void gemm_row_pointers(int64_t M, int64_t N, int64_t K, const T* A, int64_t lda, const T* const* B, const T* bias,
                       T* C, int64_t ldc, bool accumulate = false);

}  // namespace auxft
