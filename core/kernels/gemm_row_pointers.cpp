// gemm_row_pointers (see gemm_row_pointers.h). Compiled with -ffp-contract=fast
// (core/CMakeLists.txt): `acc += a * b` must become one FMA, which ISO C++
// mode (-std=c++20) otherwise forbids for these vector types.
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

// One column step of C's row c (n <= 2L columns valid) to/from two vectors.
template <typename T, typename V, int64_t L>
void load_step(const T* c, int64_t n, V& v0, V& v1) {
  if (n == 2 * L) {  // fixed-size copies: inlined as vector loads (a variable one is a libc call)
    std::memcpy(&v0, c, sizeof(V));
    std::memcpy(&v1, c + L, sizeof(V));
    return;
  }
  T tmp[2 * L] = {};
  std::memcpy(tmp, c, static_cast<size_t>(n) * sizeof(T));
  std::memcpy(&v0, tmp, sizeof(V));
  std::memcpy(&v1, tmp + L, sizeof(V));
}
template <typename T, typename V, int64_t L>
void store_step(const V& v0, const V& v1, int64_t n, T* c) {
  if (n == 2 * L) {
    std::memcpy(c, &v0, sizeof(V));
    std::memcpy(c + L, &v1, sizeof(V));
    return;
  }
  T tmp[2 * L];  // the last, partial column step
  std::memcpy(tmp, &v0, sizeof(V));
  std::memcpy(tmp + L, &v1, sizeof(V));
  std::memcpy(c, tmp, static_cast<size_t>(n) * sizeof(T));
}

// Rows [0, MR) of C: for every step of 2 vectors of columns, MR x 2
// accumulators live in registers across a block of K (MR = 8: 16 of
// AVX-512's 32), each k costing 2 loads of B, MR broadcasts of A, 2 MR FMAs.
template <typename T, int MR>
void row_block(int64_t N, int64_t K, const T* A, int64_t lda, const T* const* B, const T* bias, T* C, int64_t ldc,
               bool accumulate) {
  using V = typename Vec64<T>::type;
  constexpr int64_t L = Vec64<T>::kLanes;
  for (int64_t j = 0; j < N; j += 2 * L) {
    const int64_t n = std::min(2 * L, N - j);
    V tot0[MR], tot1[MR];  // (C +) bias + the finished K blocks
    for (int r = 0; r < MR; ++r) {
      tot0[r] = (bias ? bias[r] : T(0)) - V{};  // a broadcast (x - 0 folds away; 0 + x would not)
      tot1[r] = tot0[r];
      if (accumulate) {
        V c0, c1;
        load_step<T, V, L>(C + r * ldc + j, n, c0, c1);
        tot0[r] += c0;
        tot1[r] += c1;
      }
    }
    for (int64_t k0 = 0; k0 < K; k0 += kKBlock) {
      V acc0[MR], acc1[MR];
      for (int r = 0; r < MR; ++r) acc0[r] = acc1[r] = V{};
      const int64_t k1 = std::min(K, k0 + kKBlock);
      for (int64_t k = k0; k < k1; ++k) {
        const T* bk = B[k] + j;
        V b0, b1;
        std::memcpy(&b0, bk, sizeof(V));
        std::memcpy(&b1, bk + L, sizeof(V));
        for (int r = 0; r < MR; ++r) {
          const V a = A[r * lda + k] - V{};
          acc0[r] += a * b0;
          acc1[r] += a * b1;
        }
      }
      for (int r = 0; r < MR; ++r) {
        tot0[r] += acc0[r];
        tot1[r] += acc1[r];
      }
    }
    for (int r = 0; r < MR; ++r) store_step<T, V, L>(tot0[r], tot1[r], n, C + r * ldc + j);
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
