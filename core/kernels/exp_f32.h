// exp in float as branch-free code that GCC vectorises (glibc's expf is
// scalar, ~5x slower here). Used by the stable sigmoid/SiLU and by GELU's
// normal cdf (core/kernels/gelu_f32.h).
#pragma once

#include <bit>
#include <cstdint>

namespace auxft {

// exp(a) for a <= 0 (or NaN), branch-free so that GCC vectorises the loops
// that call it. Cephes' expf scheme: a = n ln2 + r with |r| <= ln2/2,
// exp(r) by a degree-7 polynomial, then scaling by 2^n. Max relative error
// ~1e-7 (about 1 ulp) down to the smallest denormal; 0 below -104, where
// exp(a) rounds to 0 in float. n is read from the bits of a rounded float
// (no float->int conversion, which would be undefined for NaN).
inline float exp_nonpos_f32(float a) {
  const bool underflow = a < -104.0f;
  a = underflow ? -104.0f : a;
  const float kMagic = 12582912.0f;  // 1.5 * 2^23: adding it rounds to an integer
  const float t = a * 1.44269504088896341f + kMagic;
  const float n = t - kMagic;
  float r = a - n * 0.693359375f;  // ln2 split in a high part exact in float ...
  r = r - n * -2.12194440e-4f;     // ... and the low remainder (Cody-Waite)
  float p = 1.9875691500e-4f;
  p = p * r + 1.3981999507e-3f;
  p = p * r + 8.3334519073e-3f;
  p = p * r + 4.1665795894e-2f;
  p = p * r + 1.6666665459e-1f;
  p = p * r + 5.0000001201e-1f;
  p = p * r * r + r + 1.0f;
  const int32_t ni = std::bit_cast<int32_t>(t) - std::bit_cast<int32_t>(kMagic);  // n in [-151, 0]
  // 2^n in two factors so that each stays a normal float (n alone can reach -151).
  const int32_t n1 = ni / 2, n2 = ni - n1;
  const float s1 = std::bit_cast<float>(static_cast<uint32_t>(n1 + 127) << 23);
  const float s2 = std::bit_cast<float>(static_cast<uint32_t>(n2 + 127) << 23);
  const float y = p * s1 * s2;
  return underflow ? 0.0f : y;
}

}  // namespace auxft
