// AVX-512 single-precision GEMM: packing, the 8 x 48 micro-kernel and the
// cache-blocked driver (see gemm_f32_avx512.h).
#include "core/kernels/gemm_f32_avx512.h"

#include <cstdio>
#include <cstdlib>

#if defined(__AVX512F__)
// GCC 12's AVX-512 headers build the unmasked shuffles on _mm512_undefined_ps
// and then warn -Wmaybe-uninitialized about it (a false positive in the
// headers): keep it from failing -Werror builds.
#pragma GCC diagnostic push
#if !defined(__clang__)  // a gcc-only warning group: clang would warn that it is unknown
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <immintrin.h>

#include <algorithm>
#include <new>

namespace auxft {

namespace {

constexpr int64_t MR = kGemmF32MR, NR = kGemmF32NR, KC = kGemmF32KC;
// Rows of op(A) packed at a time (a 192 KiB A block at KC = 384: L2) and
// columns of op(B) per outer block (KC x NC: 3.4 MiB of packed B; each
// 48-column panel is packed right before the row block that first uses it).
constexpr int64_t MC = 128, NC = 2304;

// Lanes [0, n) of a 16-float vector, n clamped to [0, 16].
inline __mmask16 lane_mask(int64_t n) {
  if (n <= 0) return 0;
  return n >= 16 ? static_cast<__mmask16>(0xFFFF) : static_cast<__mmask16>((1u << n) - 1u);
}

// A 64-byte aligned buffer that grows to the largest size asked and is then
// reused: one per thread and operand, so packing never allocates (or page
// faults) in steady state.
class PackBuffer {
 public:
  ~PackBuffer() { std::free(data_); }
  float* get(int64_t floats) {
    if (floats > cap_) {
      std::free(data_);
      const size_t bytes = (static_cast<size_t>(floats) * sizeof(float) + 63) / 64 * 64;
      data_ = static_cast<float*>(std::aligned_alloc(64, bytes));
      if (!data_) throw std::bad_alloc();
      cap_ = floats;
    }
    return data_;
  }

 private:
  float* data_ = nullptr;
  int64_t cap_ = 0;
};

thread_local PackBuffer tl_pack_a, tl_pack_b;

// In-register transpose of a 16 x 16 block: r[i] lane j <- r[j] lane i.
inline void transpose16(__m512 r[16]) {
  __m512 t[16], u[16];
  for (int i = 0; i < 8; ++i) {
    t[2 * i] = _mm512_unpacklo_ps(r[2 * i], r[2 * i + 1]);
    t[2 * i + 1] = _mm512_unpackhi_ps(r[2 * i], r[2 * i + 1]);
  }
  // u[4q + c], per 128-bit lane L: rows 4q..4q+3 of column 4L + c.
  for (int q = 0; q < 4; ++q) {
    u[4 * q + 0] = _mm512_shuffle_ps(t[4 * q], t[4 * q + 2], 0x44);
    u[4 * q + 1] = _mm512_shuffle_ps(t[4 * q], t[4 * q + 2], 0xEE);
    u[4 * q + 2] = _mm512_shuffle_ps(t[4 * q + 1], t[4 * q + 3], 0x44);
    u[4 * q + 3] = _mm512_shuffle_ps(t[4 * q + 1], t[4 * q + 3], 0xEE);
  }
  // 4 x 4 transpose of 128-bit lanes across u[c], u[4 + c], u[8 + c], u[12 + c].
  for (int c = 0; c < 4; ++c) {
    const __m512 v0 = _mm512_shuffle_f32x4(u[c], u[4 + c], 0x44);
    const __m512 v1 = _mm512_shuffle_f32x4(u[c], u[4 + c], 0xEE);
    const __m512 v2 = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], 0x44);
    const __m512 v3 = _mm512_shuffle_f32x4(u[8 + c], u[12 + c], 0xEE);
    r[c] = _mm512_shuffle_f32x4(v0, v2, 0x88);
    r[4 + c] = _mm512_shuffle_f32x4(v0, v2, 0xDD);
    r[8 + c] = _mm512_shuffle_f32x4(v1, v3, 0x88);
    r[12 + c] = _mm512_shuffle_f32x4(v1, v3, 0xDD);
  }
}

// Packs a panel of width W (MR or NR) and depth kc, k-major:
// dst[k * W + w] = element (k, w), zero for w >= valid.
// Contiguous: element (k, w) at src[k * ld + w].
template <int64_t W>
void pack_contiguous(const float* src, int64_t ld, int64_t valid, int64_t kc, float* dst) {
  constexpr int64_t G = (W + 15) / 16;
  __mmask16 load_mask[G], store_mask[G];
  for (int64_t g = 0; g < G; ++g) {
    store_mask[g] = lane_mask(W - 16 * g);
    load_mask[g] = lane_mask(std::min(valid, W) - 16 * g);
  }
  for (int64_t k = 0; k < kc; ++k, src += ld, dst += W)
    for (int64_t g = 0; g < G; ++g)
      _mm512_mask_storeu_ps(dst + 16 * g, store_mask[g], _mm512_maskz_loadu_ps(load_mask[g], src + 16 * g));
}

// Strided: element (k, w) at src[w * ld + k] (a transpose, 16 x 16 at a time).
template <int64_t W>
void pack_strided(const float* src, int64_t ld, int64_t valid, int64_t kc, float* dst) {
  constexpr int64_t G = (W + 15) / 16;
  for (int64_t g = 0; g < G; ++g) {
    const int64_t lanes = std::min<int64_t>(16, W - 16 * g);
    const int64_t rows = std::clamp<int64_t>(valid - 16 * g, 0, lanes);
    const __mmask16 store_mask = lane_mask(lanes);
    for (int64_t k0 = 0; k0 < kc; k0 += 16) {
      const int64_t kk = std::min<int64_t>(16, kc - k0);
      const __mmask16 k_mask = lane_mask(kk);
      __m512 r[16];
      for (int64_t i = 0; i < 16; ++i)
        r[i] = i < rows ? _mm512_maskz_loadu_ps(k_mask, src + (16 * g + i) * ld + k0) : _mm512_setzero_ps();
      transpose16(r);
      for (int64_t i = 0; i < kk; ++i) _mm512_mask_storeu_ps(dst + (k0 + i) * W + 16 * g, store_mask, r[i]);
    }
  }
}

// C tile (mr x nr, at most MR x 16 NV) = alpha * a_panel * b_panel + beta * C;
// beta == 0 never reads C. a: kc x MR, b: kc x 16 NV, both packed. NV < 3
// serves the last, narrow column panel (e.g. N = 64 = 48 + 16).
template <int NV>
void micro_tile(int64_t kc, const float* __restrict a, const float* __restrict b, float* c, int64_t ldc,
                int64_t mr, int64_t nr, float alpha, float beta) {
  __m512 acc[MR][NV];
#pragma GCC unroll 8
  for (int i = 0; i < MR; ++i)
    for (int j = 0; j < NV; ++j) acc[i][j] = _mm512_setzero_ps();
  for (int64_t k = 0; k < kc; ++k, a += MR, b += 16 * NV) {
    __m512 bv[NV];
    for (int j = 0; j < NV; ++j) bv[j] = _mm512_load_ps(b + 16 * j);
#pragma GCC unroll 8
    for (int i = 0; i < MR; ++i) {
      const __m512 ai = _mm512_set1_ps(a[i]);
      for (int j = 0; j < NV; ++j) acc[i][j] = _mm512_fmadd_ps(ai, bv[j], acc[i][j]);
    }
  }
  const __mmask16 m[3] = {lane_mask(nr), lane_mask(nr - 16), lane_mask(nr - 32)};
  const __m512 va = _mm512_set1_ps(alpha), vb = _mm512_set1_ps(beta);
#pragma GCC unroll 8
  for (int i = 0; i < MR; ++i) {
    if (i >= mr) break;
    float* row = c + i * ldc;
    for (int j = 0; j < NV; ++j) {
      if (!m[j]) break;
      // Full vectors load and store unmasked (masked stores are slower).
      const bool full = m[j] == 0xFFFF;
      __m512 out;
      if (beta == 0.f) {
        out = _mm512_mul_ps(va, acc[i][j]);
      } else {
        __m512 old = full ? _mm512_loadu_ps(row + 16 * j) : _mm512_maskz_loadu_ps(m[j], row + 16 * j);
        if (beta != 1.f) old = _mm512_mul_ps(vb, old);
        out = _mm512_fmadd_ps(va, acc[i][j], old);
      }
      if (full) _mm512_storeu_ps(row + 16 * j, out);
      else _mm512_mask_storeu_ps(row + 16 * j, m[j], out);
    }
  }
}

using Tile = void (*)(int64_t, const float*, const float*, float*, int64_t, int64_t, int64_t, float, float);

// Packs columns [col, col + cols) x rows [pc, pc + kc) of op(B), 16 * ceil(cols
// / 16) wide (the width micro_tile<NV> reads).
void pack_b_panel(bool tb, const float* B, int64_t ldb, int64_t pc, int64_t col, int64_t cols, int64_t kc,
                  float* dst) {
  const float* src = tb ? B + col * ldb + pc : B + pc * ldb + col;
  if (cols > 32) tb ? pack_strided<48>(src, ldb, cols, kc, dst) : pack_contiguous<48>(src, ldb, cols, kc, dst);
  else if (cols > 16) tb ? pack_strided<32>(src, ldb, cols, kc, dst) : pack_contiguous<32>(src, ldb, cols, kc, dst);
  else tb ? pack_strided<16>(src, ldb, cols, kc, dst) : pack_contiguous<16>(src, ldb, cols, kc, dst);
}

// C = beta * C (K == 0); beta == 0 writes zeros without reading.
void scale_c(int64_t M, int64_t N, float beta, float* C, int64_t ldc) {
  for (int64_t i = 0; i < M; ++i) {
    float* row = C + i * ldc;
    if (beta == 0.f) std::fill(row, row + N, 0.f);
    else for (int64_t j = 0; j < N; ++j) row[j] *= beta;
  }
}

}  // namespace

void gemm_f32_avx512(bool ta, bool tb, int64_t M, int64_t N, int64_t K, float alpha, const float* A,
                     int64_t lda, const float* B, int64_t ldb, float beta, float* C, int64_t ldc) {
  if (M <= 0 || N <= 0) return;
  if (K <= 0) return scale_c(M, N, beta, C, ldc);
  // K in equal blocks of at most KC; the boundaries depend on K alone.
  const int64_t k_blocks = (K + KC - 1) / KC, kc_max = (K + k_blocks - 1) / k_blocks;
  const int64_t nc_max = std::min(NC, (N + NR - 1) / NR * NR), mc_max = std::min(MC, (M + MR - 1) / MR * MR);
  float* pack_b = tl_pack_b.get(kc_max * nc_max);
  float* pack_a = tl_pack_a.get(kc_max * mc_max);
  for (int64_t jc = 0; jc < N; jc += NC) {
    const int64_t nc = std::min(NC, N - jc);
    for (int64_t pc = 0; pc < K; pc += kc_max) {
      const int64_t kc = std::min(kc_max, K - pc);
      const float beta_block = pc == 0 ? beta : 1.f;  // later K blocks add to C
      for (int64_t ic = 0; ic < M; ic += MC) {
        const int64_t mc = std::min(MC, M - ic);
        for (int64_t ir = 0; ir < mc; ir += MR) {
          const int64_t row = ic + ir, rows = std::min(MR, mc - ir);
          float* dst = pack_a + ir * kc;
          if (ta) pack_contiguous<MR>(A + pc * lda + row, lda, rows, kc, dst);
          else pack_strided<MR>(A + row * lda + pc, lda, rows, kc, dst);
        }
        for (int64_t jr = 0; jr < nc; jr += NR) {
          float* b_panel = pack_b + jr * kc;
          const int64_t cols = std::min(NR, nc - jr);
          // Each B panel is packed right before its first use (the first
          // row block), so it is still in L1 for the micro-kernels.
          if (ic == 0) pack_b_panel(tb, B, ldb, pc, jc + jr, cols, kc, b_panel);
          const Tile tile = cols > 32 ? micro_tile<3> : cols > 16 ? micro_tile<2> : micro_tile<1>;
          for (int64_t ir = 0; ir < mc; ir += MR)
            tile(kc, pack_a + ir * kc, b_panel, C + (ic + ir) * ldc + jc + jr, ldc, std::min(MR, mc - ir), cols,
                 alpha, beta_block);
        }
      }
    }
  }
}

}  // namespace auxft

#pragma GCC diagnostic pop

#else  // no AVX-512: gemm.cpp never calls this (kHaveGemmF32Avx512 is false)

namespace auxft {

void gemm_f32_avx512(bool, bool, int64_t, int64_t, int64_t, float, const float*, int64_t, const float*, int64_t,
                     float, float*, int64_t) {
  std::fprintf(stderr, "gemm_f32_avx512: built without AVX-512\n");
  std::abort();
}

}  // namespace auxft

#endif
