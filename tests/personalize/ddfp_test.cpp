// DDFP: the reference's box -> grid mapping and the pooling modes, on
// hand-computed cases.
#include "personalize/ddfp.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace auxft::personalize {
namespace {

TEST(Ddfp, FloorStartCeilEndInclusive) {
  // 672 input, 48 grid (1/14): x 0..14 covers columns 0..1 (2 cells, not 1).
  GridRegion r = box_to_region({0, 0, 14, 14}, 672, 672, 48, 48);
  EXPECT_EQ(r.c0, 0);
  EXPECT_EQ(r.c1, 1);
  EXPECT_EQ(r.r0, 0);
  EXPECT_EQ(r.r1, 1);
  // 20..41 px: 20/14 = 1.43 -> 1, 41/14 = 2.93 -> 3, inclusive: 1..3.
  r = box_to_region({20, 30, 41, 43}, 672, 672, 48, 48);
  EXPECT_EQ(r.c0, 1);
  EXPECT_EQ(r.c1, 3);
  EXPECT_EQ(r.r0, 2);   // 30/14 = 2.14
  EXPECT_EQ(r.r1, 4);   // 43/14 = 3.07 -> 4
  EXPECT_EQ(r.cells(), 9);
}

TEST(Ddfp, ClampsNegativeStartAndTruncatesEnd) {
  const GridRegion r = box_to_region({-30, -5, 700, 671}, 672, 672, 48, 48);
  EXPECT_EQ(r.c0, 0);
  EXPECT_EQ(r.r0, 0);
  EXPECT_EQ(r.c1, 47);
  EXPECT_EQ(r.r1, 47);
}

TEST(Ddfp, StartPastTheMapPoolsTheLastCellInsteadOfNaN) {
  // The reference slices [48:...] -> empty -> NaN mean; we clamp the start.
  const GridRegion r = box_to_region({680, 690, 700, 720}, 672, 672, 48, 48);
  EXPECT_EQ(r.c0, 47);
  EXPECT_EQ(r.c1, 47);
  EXPECT_EQ(r.r0, 47);
  EXPECT_EQ(r.r1, 47);
}

TEST(Ddfp, HeightRatioMultipliesXAsTheReference) {
  // Input 64 (h) x 128 (w), map 8 x 8: s = (8/64, 8/128, ...), x uses 8/64.
  const GridRegion r = box_to_region({16, 16, 24, 24}, 64, 128, 8, 8);
  EXPECT_EQ(r.c0, 2);  // 16 * 1/8
  EXPECT_EQ(r.c1, 3);  // 24 * 1/8
  EXPECT_EQ(r.r0, 1);  // 16 * 1/16
  EXPECT_EQ(r.r1, 2);  // ceil(24/16) = 2
}

TEST(Ddfp, ExclusiveEndOption) {
  GridRegion r = box_to_region({0, 0, 14, 14}, 672, 672, 48, 48, true);
  EXPECT_EQ(r.c1, 0);
  EXPECT_EQ(r.r1, 0);
  r = box_to_region({5, 5, 6, 6}, 672, 672, 48, 48, true);  // sub-cell box keeps one cell
  EXPECT_EQ(r.cells(), 1);
}

// Map (C=2, 3x3): channel 0 = 1..9 row-major, channel 1 = 10 * channel 0.
std::vector<float> test_map() {
  std::vector<float> m(18);
  for (int i = 0; i < 9; ++i) {
    m[i] = static_cast<float>(i + 1);
    m[9 + i] = 10.0f * static_cast<float>(i + 1);
  }
  return m;
}

TEST(Ddfp, PoolModes) {
  const auto m = test_map();
  // Rows 0..1, cols 1..2: values 2, 3, 5, 6.
  const GridRegion r{0, 1, 1, 2};
  auto mean = pool_region(m.data(), 2, 3, 3, r, PoolMode::mean);
  ASSERT_EQ(mean.size(), 2u);
  EXPECT_FLOAT_EQ(mean[0], 4.0f);
  EXPECT_FLOAT_EQ(mean[1], 40.0f);
  auto mx = pool_region(m.data(), 2, 3, 3, r, PoolMode::max);
  EXPECT_FLOAT_EQ(mx[0], 6.0f);
  auto med = pool_region(m.data(), 2, 3, 3, r, PoolMode::median);
  EXPECT_FLOAT_EQ(med[0], 3.0f);  // lower median of 2, 3, 5, 6 (torch.median)
  EXPECT_FLOAT_EQ(med[1], 30.0f);
  auto ms = pool_region(m.data(), 2, 3, 3, r, PoolMode::mean_std);
  ASSERT_EQ(ms.size(), 4u);
  EXPECT_FLOAT_EQ(ms[0], 4.0f);
  EXPECT_FLOAT_EQ(ms[1], 40.0f);
  // unbiased std of 2, 3, 5, 6: sum sq dev = 4 + 1 + 1 + 4 = 10, / 3.
  EXPECT_NEAR(ms[2], std::sqrt(10.0 / 3.0), 1e-6);
  EXPECT_NEAR(ms[3], 10.0 * std::sqrt(10.0 / 3.0), 1e-5);
  // One cell: std 0 (the reference's NaN fixed).
  auto one = pool_region(m.data(), 2, 3, 3, GridRegion{2, 2, 2, 2}, PoolMode::mean_std);
  EXPECT_FLOAT_EQ(one[0], 9.0f);
  EXPECT_FLOAT_EQ(one[2], 0.0f);
}

TEST(Ddfp, EndToEndOnAFeatureMap) {
  const auto m = test_map();
  // 3x3 map from a 42x42 input (1/14): box 14..27 -> cols 1..2 (ceil 27/14 = 2), rows 0..0.
  const auto v = ddfp(m.data(), 2, 3, 3, 42, 42, {14, 0, 27, 0}, PoolMode::mean);
  EXPECT_FLOAT_EQ(v[0], 2.5f);
  EXPECT_THROW(pool_region(m.data(), 2, 3, 3, GridRegion{0, 3, 0, 0}, PoolMode::mean), std::invalid_argument);
  EXPECT_THROW(parse_pool_mode("skewness"), std::invalid_argument);
}

}  // namespace
}  // namespace auxft::personalize
