// gelu_f32 / normal_cdf_f32 (core/kernels/gelu_f32.h) against std::erfc in
// double, over a dense grid of floats (every 37th bit pattern) on [-16, 10],
// plus the special values. Bounds: |Phi - ref| <= 1.5e-7 absolute everywhere
// (measured 1.03e-7), relative <= 6e-7 where ref is a normal float (measured
// ~4.3 ulp), so GELU(x) = x Phi(x) is within 1.5e-7 |x| of exact: far below
// the 1e-4 relative of the DINOv2 parity tests.
#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>

#include "core/kernels/gelu_f32.h"

namespace auxft {
namespace {

double reference_cdf(float x) { return 0.5 * std::erfc(-static_cast<double>(x) * 0.70710678118654752440); }

// Next grid point: 37 float steps further from -16 towards +10 (through 0).
float grid_step(float x) {
  const uint32_t bits = std::bit_cast<uint32_t>(x);
  if (x < 0.0f) {
    const float next = std::bit_cast<float>(bits - 37u);
    return next < 0.0f && next > -1e-38f ? 0.0f : next;  // crossed into the denormals/zero
  }
  return std::bit_cast<float>(bits + 37u);
}

TEST(GeluF32, NormalCdfMatchesErfcOnDenseGrid) {
  double max_abs = 0.0, max_rel = 0.0;
  float worst_abs_x = 0.0f, worst_rel_x = 0.0f;
  int64_t points = 0;
  for (float x = -16.0f; x <= 10.0f; x = grid_step(x), ++points) {
    const double ref = reference_cdf(x);
    const double got = normal_cdf_f32(x);
    const double abs_err = std::fabs(got - ref);
    if (abs_err > max_abs) max_abs = abs_err, worst_abs_x = x;
    if (ref >= std::numeric_limits<float>::min()) {
      const double rel = abs_err / ref;
      if (rel > max_rel) max_rel = rel, worst_rel_x = x;
    }
  }
  EXPECT_GT(points, 20000000);
  EXPECT_LE(max_abs, 1.5e-7) << "at x = " << worst_abs_x;
  EXPECT_LE(max_rel, 6e-7) << "at x = " << worst_rel_x;
}

TEST(GeluF32, GeluMatchesReferenceOnDenseGrid) {
  double worst = 0.0;
  float worst_x = 0.0f;
  for (float x = -16.0f; x <= 10.0f; x = grid_step(x)) {
    const double ref = static_cast<double>(x) * reference_cdf(x);
    // 1.5e-7 |x| from Phi, plus half an ulp of the float product and a denormal's step.
    const double bound = 1.5e-7 * std::fabs(x) + 6e-8 * std::fabs(ref) + 1.5e-45;
    const double ratio = std::fabs(gelu_f32(x) - ref) / bound;
    if (ratio > worst) worst = ratio, worst_x = x;
  }
  EXPECT_LE(worst, 1.0) << "at x = " << worst_x;
}

TEST(GeluF32, SpecialValues) {
  const float inf = std::numeric_limits<float>::infinity();
  const float denorm = std::numeric_limits<float>::denorm_min();
  EXPECT_EQ(gelu_f32(0.0f), 0.0f);
  EXPECT_TRUE(std::signbit(gelu_f32(-0.0f)));
  EXPECT_EQ(gelu_f32(inf), inf);
  EXPECT_TRUE(std::isnan(gelu_f32(-inf)));  // -inf * 0, as torch and std::erfc give
  EXPECT_TRUE(std::isnan(gelu_f32(std::numeric_limits<float>::quiet_NaN())));
  EXPECT_TRUE(std::isnan(normal_cdf_f32(std::numeric_limits<float>::quiet_NaN())));
  EXPECT_EQ(normal_cdf_f32(inf), 1.0f);
  EXPECT_EQ(normal_cdf_f32(-inf), 0.0f);
  EXPECT_EQ(normal_cdf_f32(-20.0f), 0.0f);
  EXPECT_EQ(gelu_f32(30.0f), 30.0f);
  // Denormal inputs: Phi = 1/2, so GELU(x) = x/2 rounded like the double reference.
  for (float x : {denorm, -denorm, 1e-40f, -3e-39f, std::numeric_limits<float>::min()})
    EXPECT_EQ(gelu_f32(x), static_cast<float>(static_cast<double>(x) * reference_cdf(x))) << x;
  // A value in the far tail, by hand: Phi(-10) = 7.6198530241605e-24.
  EXPECT_NEAR(normal_cdf_f32(-10.0f), 7.6198530241605e-24, 7.6198530241605e-24 * 6e-7);
}

}  // namespace
}  // namespace auxft
