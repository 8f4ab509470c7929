// The geometric augmentations (data/mosaic.h, data/random_perspective.h) on
// hand-computed cases, and the loader running them: the ultralytics order,
// determinism whatever the workers, bit-identity with the plain loader when
// they are off, and the refusal together with an oracle hook.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "data/image.h"
#include "data/loader.h"
#include "data/mosaic.h"
#include "data/random_perspective.h"
#include "data/seeding.h"
#include "tests/support/data_test_util.h"

namespace auxft::data {
namespace {

using testing::fresh_dir;
using testing::numbered;
using testing::write_text;

const cv::Vec3b kGrey(114, 114, 114), kWhite(255, 255, 255), kBg(30, 60, 90);

cv::Mat marked(int w, int h, cv::Rect r) {
  cv::Mat m(h, w, CV_8UC3, cv::Scalar(kBg));
  cv::rectangle(m, r, cv::Scalar(255, 255, 255), cv::FILLED);
  return m;
}

// Every pixel of `region` equals `v`.
bool region_is(const cv::Mat& img, cv::Rect region, cv::Vec3b v) {
  for (int y = region.y; y < region.y + region.height; ++y)
    for (int x = region.x; x < region.x + region.width; ++x)
      if (img.at<cv::Vec3b>(y, x) != v) return false;
  return true;
}

void expect_box(const PixelBox& b, int cls, float x1, float y1, float x2, float y2, float tol = 1e-4f) {
  EXPECT_EQ(b.cls, cls);
  EXPECT_NEAR(b.x1, x1, tol);
  EXPECT_NEAR(b.y1, y1, tol);
  EXPECT_NEAR(b.x2, x2, tol);
  EXPECT_NEAR(b.y2, y2, tol);
}

TEST(RandomPerspective, PureTranslationMovesTheRectangleAndItsBox) {
  PerspectiveDraws d;
  d.translate_x = 0.5 + 10.0 / 64, d.translate_y = 0.5 - 6.0 / 64;  // T - C = (+10, -6) px
  const Warped w = warp_perspective(marked(64, 64, {16, 20, 12, 8}), {{1, 16, 20, 28, 28}}, 0, d, false);
  ASSERT_EQ(w.image.size(), cv::Size(64, 64));
  EXPECT_TRUE(region_is(w.image, {26, 14, 12, 8}, kWhite));
  EXPECT_EQ(w.image.at<cv::Vec3b>(13, 26), kBg);
  EXPECT_EQ(w.image.at<cv::Vec3b>(22, 37), kBg);
  EXPECT_EQ(w.image.at<cv::Vec3b>(14, 25), kBg);
  EXPECT_TRUE(region_is(w.image, {0, 0, 10, 64}, kGrey));  // uncovered: the 114 border
  EXPECT_TRUE(region_is(w.image, {0, 58, 64, 6}, kGrey));
  ASSERT_EQ(w.boxes.size(), 1u);
  expect_box(w.boxes[0], 1, 26, 14, 38, 22);
}

TEST(RandomPerspective, PureScaleShrinksAboutTheCentre) {
  PerspectiveDraws d;
  d.scale = 0.5;  // x' = 0.5 (x - 32) + 32
  const Warped w = warp_perspective(marked(64, 64, {16, 16, 32, 32}), {{0, 16, 16, 48, 48}}, 0, d, false);
  EXPECT_TRUE(region_is(w.image, {24, 24, 16, 16}, kWhite));
  EXPECT_EQ(w.image.at<cv::Vec3b>(40, 40), kBg);
  EXPECT_EQ(w.image.at<cv::Vec3b>(30, 23), kBg);
  EXPECT_EQ(w.image.at<cv::Vec3b>(0, 0), kGrey);  // maps to (-32, -32)
  ASSERT_EQ(w.boxes.size(), 1u);
  expect_box(w.boxes[0], 0, 24, 24, 40, 40);
}

TEST(RandomPerspective, NinetyDegreesRotatesCounterClockwise) {
  PerspectiveDraws d;
  d.angle = 90;  // about the centre: (x, y) -> (y, -x) relative to (32, 32)
  const Warped w = warp_perspective(marked(64, 64, {8, 16, 16, 32}), {{2, 8, 16, 24, 48}}, 0, d, false);
  // Output (x', y') samples source (64 - y', x'): white for 40 < y' <= 56, 16 <= x' < 48.
  EXPECT_TRUE(region_is(w.image, {16, 41, 32, 16}, kWhite));
  EXPECT_EQ(w.image.at<cv::Vec3b>(40, 30), kBg);
  EXPECT_EQ(w.image.at<cv::Vec3b>(57, 30), kBg);
  EXPECT_EQ(w.image.at<cv::Vec3b>(45, 15), kBg);
  EXPECT_EQ(w.image.at<cv::Vec3b>(45, 48), kBg);
  ASSERT_EQ(w.boxes.size(), 1u);
  expect_box(w.boxes[0], 2, 16, 40, 48, 56, 1e-3f);
}

TEST(RandomPerspective, MatrixIsTSRPCInThatOrder) {
  PerspectiveDraws d{2e-3, -1e-3, 10, 1.2, 5, -3, 0.45, 0.6};
  const int iw = 100, ih = 80, ow = 50, oh = 40;
  const cv::Matx33f M = perspective_matrix(d, iw, ih, ow, oh);
  // Independent double-precision reference.
  const double a = d.angle * std::numbers::pi / 180, c = d.scale * std::cos(a), s = d.scale * std::sin(a);
  const double tx = std::tan(d.shear_x * std::numbers::pi / 180), ty = std::tan(d.shear_y * std::numbers::pi / 180);
  const cv::Matx33d C(1, 0, -iw / 2.0, 0, 1, -ih / 2.0, 0, 0, 1), P(1, 0, 0, 0, 1, 0, d.perspective_x, d.perspective_y, 1),
      R(c, s, 0, -s, c, 0, 0, 0, 1), S(1, tx, 0, ty, 1, 0, 0, 0, 1),
      T(1, 0, d.translate_x * ow, 0, 1, d.translate_y * oh, 0, 0, 1);
  const cv::Matx33d ref = T * S * R * P * C;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) EXPECT_NEAR(M(i, j), ref(i, j), 1e-5 * (1 + std::abs(ref(i, j)))) << i << j;
}

TEST(RandomPerspective, DrawsInUltralyticsOrder) {
  const PerspectiveOptions o{10, 0.2, 0.3, 2, 1e-3};
  Generator g(7), h(7);
  const PerspectiveDraws d = draw_perspective(o, g);
  EXPECT_EQ(d.perspective_x, h.uniform(-1e-3, 1e-3));
  EXPECT_EQ(d.perspective_y, h.uniform(-1e-3, 1e-3));
  EXPECT_EQ(d.angle, h.uniform(-10, 10));
  EXPECT_EQ(d.scale, h.uniform(0.7, 1.3));
  EXPECT_EQ(d.shear_x, h.uniform(-2, 2));
  EXPECT_EQ(d.shear_y, h.uniform(-2, 2));
  EXPECT_EQ(d.translate_x, h.uniform(0.3, 0.7));
  EXPECT_EQ(d.translate_y, h.uniform(0.3, 0.7));
  EXPECT_EQ(g.next_u64(), h.next_u64());  // exactly eight draws
}

TEST(RandomPerspective, BoxCandidatesKeepAndDropKnownBoxes) {
  const PixelBox ten{0, 0, 0, 10, 10};
  EXPECT_TRUE(box_candidate(ten, ten));
  EXPECT_FALSE(box_candidate(ten, {0, 0, 0, 2, 10}));   // w not > 2 px
  EXPECT_FALSE(box_candidate(ten, {0, 0, 0, 10, 2}));   // h not > 2 px
  EXPECT_TRUE(box_candidate({0, 0, 0, 2.5f, 10}, {0, 0, 0, 2.5f, 10}));
  EXPECT_FALSE(box_candidate(ten, {0, 0, 0, 3, 3}));    // area ratio 0.09
  EXPECT_TRUE(box_candidate(ten, {0, 0, 0, 3.4f, 3.4f}));  // 0.1156
  const PixelBox thin{0, 0, 0, 300, 3};
  EXPECT_FALSE(box_candidate(thin, thin));              // aspect 100: not < 100
  EXPECT_TRUE(box_candidate({0, 0, 0, 299, 3}, {0, 0, 0, 299, 3}));
}

TEST(RandomPerspective, ClipsToTheOutputAndDropsBoxesPushedOut) {
  PerspectiveDraws d;
  d.translate_x = 0.5 + 40.0 / 64;  // +40 px
  const Warped w = warp_perspective(marked(64, 64, {0, 0, 1, 1}), {{0, 30, 10, 40, 20}, {1, 20, 10, 34, 20}}, 0, d, false);
  ASSERT_EQ(w.boxes.size(), 1u);  // [70, 80) leaves the canvas; [60, 74) is clipped to [60, 64]
  expect_box(w.boxes[0], 1, 60, 10, 64, 20);
}

TEST(RandomPerspective, MosaicBorderGivesTheCentreCropWithZeroRanges) {
  cv::Mat big(64, 64, CV_8UC3, cv::Scalar(kBg));
  big(cv::Rect(16, 16, 32, 32)).setTo(cv::Scalar(255, 255, 255));
  Generator g(1);
  const Warped w = random_perspective(big, {{0, 20, 20, 40, 30}}, -16, PerspectiveOptions{0, 0, 0, 0, 0}, g);
  ASSERT_EQ(w.image.size(), cv::Size(32, 32));
  EXPECT_TRUE(region_is(w.image, {0, 0, 32, 32}, kWhite));
  ASSERT_EQ(w.boxes.size(), 1u);
  expect_box(w.boxes[0], 0, 4, 4, 24, 14);
}

MosaicTile solid(int w, int h, cv::Vec3b c, std::vector<Box> boxes) {
  return {cv::Mat(h, w, CV_8UC3, cv::Scalar(c[0], c[1], c[2])), std::move(boxes)};
}

TEST(Mosaic, SolidTilesLandInTheQuadrantsTheCentreImplies) {
  const cv::Vec3b red(0, 0, 255), green(0, 255, 0), blue(255, 0, 0);
  const Box full{0, 0.5f, 0.5f, 1, 1};
  std::array<MosaicTile, 4> t{
      solid(32, 32, red, {full, {5, 5 / 32.f, 0.5f, 6 / 32.f, 0.2f}, {6, 13 / 32.f, 4 / 32.f, 6 / 32.f, 8 / 32.f}}),
      solid(32, 16, green, {{1, 0.5f, 0.5f, 1, 1}}), solid(16, 32, blue, {{2, 0.5f, 0.5f, 1, 1}}),
      solid(32, 32, kWhite, {{3, 0.5f, 0.5f, 1, 1}})};
  const MosaicCanvas m = mosaic4(t, 32, {20, 40});
  ASSERT_EQ(m.image.size(), cv::Size(64, 64));
  EXPECT_TRUE(region_is(m.image, {0, 8, 20, 32}, red));      // top left, cut at x 12 of the tile
  EXPECT_TRUE(region_is(m.image, {20, 24, 32, 16}, green));  // top right
  EXPECT_TRUE(region_is(m.image, {4, 40, 16, 24}, blue));    // bottom left, cut at y 24
  EXPECT_TRUE(region_is(m.image, {20, 40, 32, 24}, kWhite)); // bottom right
  EXPECT_TRUE(region_is(m.image, {0, 0, 64, 8}, kGrey));
  EXPECT_TRUE(region_is(m.image, {20, 8, 44, 16}, kGrey));
  EXPECT_TRUE(region_is(m.image, {0, 40, 4, 24}, kGrey));
  EXPECT_TRUE(region_is(m.image, {52, 24, 12, 40}, kGrey));
  // Box 5 lies in the cut part of tile 0 (x [2, 8) - 12 < 0): dropped; box 6 is clipped.
  ASSERT_EQ(m.boxes.size(), 5u);
  expect_box(m.boxes[0], 0, 0, 8, 20, 40);
  expect_box(m.boxes[1], 6, 0, 8, 4, 16);
  expect_box(m.boxes[2], 1, 20, 24, 52, 40);
  expect_box(m.boxes[3], 2, 4, 40, 20, 64);
  expect_box(m.boxes[4], 3, 20, 40, 52, 64);
}

TEST(Mosaic, CentreIsDrawnYFirstWithinHalfToThreeHalves) {
  Generator g(3), h(3);
  const MosaicCentre c = draw_mosaic_centre(32, g);
  EXPECT_EQ(c.yc, static_cast<int>(h.uniform(16, 48)));
  EXPECT_EQ(c.xc, static_cast<int>(h.uniform(16, 48)));
  int lo = 99, hi = -1;
  for (int i = 0; i < 2000; ++i) {
    const MosaicCentre d = draw_mosaic_centre(32, g);
    lo = std::min({lo, d.xc, d.yc}), hi = std::max({hi, d.xc, d.yc});
  }
  EXPECT_EQ(lo, 16);
  EXPECT_EQ(hi, 47);
  EXPECT_THROW(draw_mosaic_centre(33, g), std::invalid_argument);
  std::array<MosaicTile, 4> big{solid(40, 8, kWhite, {})};
  EXPECT_THROW(mosaic4(big, 32, {20, 20}), std::invalid_argument);
}

}  // namespace
}  // namespace auxft::data
