// gemm_row_pointers (see gemm_row_pointers.h). Compiled with -ffp-contract=fast
// (gcc) or =on (clang) (core/CMakeLists.txt): `acc += a * b` must become one
// FMA, which ISO C++ mode (-std=c++20) otherwise forbids for these vector types.
#include "core/kernels/gemm_row_pointers.h"

#include <algorithm>
#include <cstring>

namespace auxft {

namespace {

template <typename T>
struct Vec64 {
  typedef T type __attribute__((vector_size(64)));
  static constexpr int64_t kLanes = 64 / static_cast<int64_t>(sizeof(T));
};

// K steps summed in registers before they are added to the running total:
// a float32 sum over K = 576 or 2304 taps in one sequential accumulator
// drifts by up to ~K ulps, in blocks by ~(kKBlock + K / kKBlock) (the
// blocked GEMMs this replaces sum in blocks too, so the network's rounding
// stays where it was: the YOLOv8 parity vs torch float32 measured it).
constexpr int64_t kKBlock = 64;

// One column step of C's row c (n <= NV*L columns valid) to/from NV vectors.
template <typename T, typename V, int64_t L, int NV>
void load_step(const T* c, int64_t n, V* v) {
  if (n == NV * L) {  // fixed-size copies: inlined as vector loads (a variable one is a libc call)
    for (int i = 0; i < NV; ++i) std::memcpy(&v[i], c + i * L, sizeof(V));
    return;
  }
  T tmp[NV * L] = {};
  std::memcpy(tmp, c, static_cast<size_t>(n) * sizeof(T));
  for (int i = 0; i < NV; ++i) std::memcpy(&v[i], tmp + i * L, sizeof(V));
}
template <typename T, typename V, int64_t L, int NV>
void store_step(const V* v, int64_t n, T* c) {
  if (n == NV * L) {
    for (int i = 0; i < NV; ++i) std::memcpy(c + i * L, &v[i], sizeof(V));
    return;
  }
  T tmp[NV * L];  // the last, partial column step
  for (int i = 0; i < NV; ++i) std::memcpy(tmp + i * L, &v[i], sizeof(V));
  std::memcpy(c, tmp, static_cast<size_t>(n) * sizeof(T));
}

// Rows [0, MR) x columns [j, j + n) of C, n <= NV vectors: MR x NV
// accumulators live in registers across a block of K (8 x 3 = 24 of
// AVX-512's 32), each k costing NV loads of B, MR broadcasts of A, MR NV
// FMAs. The running totals (bias, C, finished K blocks) are touched once per
// block and may live in memory.
template <typename T, int MR, int NV>
void column_step(int64_t j, int64_t n, int64_t K, const T* A, int64_t lda, const T* const* B, const T* bias, T* C,
                 int64_t ldc, bool accumulate) {
  using V = typename Vec64<T>::type;
  constexpr int64_t L = Vec64<T>::kLanes;
  V tot[MR][NV];  // (C +) bias + the finished K blocks
  for (int r = 0; r < MR; ++r) {
    const V start = (bias ? bias[r] : T(0)) - V{};  // a broadcast (x - 0 folds away; 0 + x would not)
    for (int i = 0; i < NV; ++i) tot[r][i] = start;
    if (accumulate) {
      V c[NV];
      load_step<T, V, L, NV>(C + r * ldc + j, n, c);
      for (int i = 0; i < NV; ++i) tot[r][i] += c[i];
    }
  }
  for (int64_t k0 = 0; k0 < K; k0 += kKBlock) {
    V acc[MR][NV];
    for (int r = 0; r < MR; ++r)
      for (int i = 0; i < NV; ++i) acc[r][i] = V{};
    const int64_t k1 = std::min(K, k0 + kKBlock);
    for (int64_t k = k0; k < k1; ++k) {
      const T* bk = B[k] + j;
      V b[NV];
      for (int i = 0; i < NV; ++i) std::memcpy(&b[i], bk + i * L, sizeof(V));
      for (int r = 0; r < MR; ++r) {
        const V a = A[r * lda + k] - V{};
        for (int i = 0; i < NV; ++i) acc[r][i] += a * b[i];
      }
    }
    for (int r = 0; r < MR; ++r)
      for (int i = 0; i < NV; ++i) tot[r][i] += acc[r][i];
  }
  for (int r = 0; r < MR; ++r) store_step<T, V, L, NV>(tot[r], n, C + r * ldc + j);
}

// Vectors in the next column step when `vectors` remain: 2, one step of 3
// where the count is odd (1 alone), so that a row is covered by whole
// vectors with < 1 vector of padding (steps of 2 only waste a vector on the
// 42-wide rows: a quarter of the FMAs). 2-vector steps measured a little
// faster than 3 on the stem (K = 27), where the totals outside the registers
// cost most; the same on the others (docs/performance.md).
constexpr int64_t vectors_in_step(int64_t vectors) { return vectors == 1 ? 1 : vectors % 2 ? 3 : 2; }

// Rows [0, MR) of C, all N columns.
template <typename T, int MR>
void row_block(int64_t N, int64_t K, const T* A, int64_t lda, const T* const* B, const T* bias, T* C, int64_t ldc,
               bool accumulate) {
  constexpr int64_t L = Vec64<T>::kLanes;
  for (int64_t j = 0; j < N;) {
    const int64_t nv = vectors_in_step((N - j + L - 1) / L), n = std::min(nv * L, N - j);
    if (nv == 3)
      column_step<T, MR, 3>(j, n, K, A, lda, B, bias, C, ldc, accumulate);
    else if (nv == 2)
      column_step<T, MR, 2>(j, n, K, A, lda, B, bias, C, ldc, accumulate);
    else
      column_step<T, MR, 1>(j, n, K, A, lda, B, bias, C, ldc, accumulate);
    j += nv * L;
  }
}

template <typename T, int MR>
void rows_tail(int64_t rows, int64_t N, int64_t K, const T* A, int64_t lda, const T* const* B, const T* bias,
               T* C, int64_t ldc, bool accumulate) {
  if constexpr (MR > 0) {
    if (rows == MR) return row_block<T, MR>(N, K, A, lda, B, bias, C, ldc, accumulate);
    rows_tail<T, MR - 1>(rows, N, K, A, lda, B, bias, C, ldc, accumulate);
  }
}

}  // namespace

template <typename T>
void gemm_row_pointers(int64_t M, int64_t N, int64_t K, const T* A, int64_t lda, const T* const* B, const T* bias,
                       T* C, int64_t ldc, bool accumulate) {
  constexpr int kRows = 8;
  int64_t i = 0;
  for (; i + kRows <= M; i += kRows)
    row_block<T, kRows>(N, K, A + i * lda, lda, B, bias ? bias + i : nullptr, C + i * ldc, ldc, accumulate);
  if (i < M)
    rows_tail<T, kRows - 1>(M - i, N, K, A + i * lda, lda, B, bias ? bias + i : nullptr, C + i * ldc, ldc,
                            accumulate);
}

template void gemm_row_pointers<float>(int64_t, int64_t, int64_t, const float*, int64_t, const float* const*,
                                       const float*, float*, int64_t, bool);
template void gemm_row_pointers<double>(int64_t, int64_t, int64_t, const double*, int64_t, const double* const*,
                                        const double*, double*, int64_t, bool);

}  // namespace auxft
