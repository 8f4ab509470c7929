// Exact-form GELU in float, y = x * Phi(x), as branch-free code that GCC
// vectorises (std::erfc is scalar and, in double, cost DINOv2 ~17 % of its
// forward). Phi is the standard normal cdf; with u = |x|,
//
//   Phi(-u) = erfc(u / sqrt2) / 2 = exp(-u^2/2) * P(q) / (2 (1 + 1.5 u)),
//   q = (u - 3) / (u + 3) in [-1, 1) for u in [0, inf),
//
// where P is a degree-10 polynomial fitted (Chebyshev interpolation in long
// double, coefficients rounded to float) to (1 + 1.5 u) exp(u^2/2) erfc(u/sqrt2),
// a smooth function of q between 1 and ~1.2; its relative fit error is 5e-8.
// (The q mapping is the one of N. Juffa's published erfcf.) Working in x, not
// x/sqrt2, avoids rounding the argument (a 2 x^2 ulp relative error in the far
// tail), and u^2 is split exactly (Dekker's product, no FMA needed) so that
// exp(-u^2/2) keeps its 1-ulp accuracy for large u. Phi(x) = 1 - Phi(-u) for
// x >= 0; |x| <= 0.5 uses a Taylor series instead (see below).
// Measured against std::erfc in double (tests/ops/gelu_f32_forward_test.cpp),
// dense grid on [-16, 10]: Phi within 1.03e-7 absolute and 4.3 ulp relative,
// so GELU(x) = x Phi(x) within 1.5e-7 |x|.
#pragma once

#include "core/kernels/exp_f32.h"

namespace auxft {

// u * u = hi + lo exactly (Dekker's two-product with Veltkamp's split; u <= 16).
inline void square_exact_f32(float u, float& hi, float& lo) {
  const float c = u * 4097.0f;  // 2^12 + 1: splits u into two 12-bit halves
  const float uh = c - (c - u);
  const float ul = u - uh;
  hi = u * u;
  lo = ((uh * uh - hi) + 2.0f * uh * ul) + ul * ul;
}

// Phi(x) for float x; NaN for NaN.
inline float normal_cdf_f32(float x) {
  float u = x < 0.0f ? -x : x;
  // Phi(-16) ~ 6e-58 is 0 in float; the clamp keeps q finite for |x| = inf.
  // NaN fails the compare and becomes 16: the caller's x * Phi restores it.
  u = u < 16.0f ? u : 16.0f;
  const float q = (u - 3.0f) / (u + 3.0f);
  float p = 1.912913722e-04f;
  p = p * q + 6.918449071e-05f;
  p = p * q - 1.551884809e-03f;
  p = p * q - 7.773889229e-04f;
  p = p * q + 9.949816391e-03f;
  p = p * q + 5.972324871e-04f;
  p = p * q - 7.430642098e-02f;
  p = p * q + 1.817018986e-01f;
  p = p * q - 1.725228131e-01f;
  p = p * q - 8.317751437e-02f;
  p = p * q + 1.336653471e+00f;
  float sq_hi = 0.0f, sq_lo = 0.0f;
  square_exact_f32(u, sq_hi, sq_lo);
  // exp(-(hi + lo)/2) = exp(-hi/2) (1 - lo/2); |lo| <= ulp(hi)/2 is tiny.
  const float e = exp_nonpos_f32(-0.5f * sq_hi) * (1.0f - 0.5f * sq_lo);
  const float lower = e * p / (2.0f + 3.0f * u);  // Phi(-u)
  const float tail_cdf = x < 0.0f ? lower : 1.0f - lower;
  // Near 0, P's alternating terms at q ~ -1 cost ~3 ulp of 0.5: use the Taylor
  // series Phi(x) = 1/2 + x/sqrt(2 pi) * sum (-x^2/2)^n / (n! (2n + 1)) instead,
  // whose truncation after n = 6 is < 1e-9 for |x| <= 0.5.
  const float z = x * x;
  float s = 1.0f / 599040.0f;  // n = 6: 1 / (2^6 6! 13)
  s = s * z - 1.0f / 42240.0f;  // n = 5: 1 / (2^5 5! 11)
  s = s * z + 1.0f / 3456.0f;   // n = 4
  s = s * z - 1.0f / 336.0f;    // n = 3
  s = s * z + 1.0f / 40.0f;     // n = 2
  s = s * z - 1.0f / 6.0f;      // n = 1
  s = s * z + 1.0f;             // n = 0
  const float near_cdf = 0.5f + x * (0.398942280401432678f * s);
  const float cdf = u <= 0.5f ? near_cdf : tail_cdf;
  return x != x ? x : cdf;
}

inline float gelu_f32(float x) { return x * normal_cdf_f32(x); }

}  // namespace auxft
