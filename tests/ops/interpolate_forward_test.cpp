// Forward values of interpolate_area / _bilinear / _bicubic against three
// independent references:
//  (a) small cases worked out by hand (the arithmetic is in the comments);
//  (b) OpenCV cv::resize on CV_32F where its conventions agree with torch's;
//  (c) torch 1.13 F.interpolate itself, via tests/ops/ref/interpolate_ref.py.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include "core/npy.h"
#include "core/ops/interpolate_separable.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "tests/support/reference.h"

#ifdef AUXFT_HAVE_OPENCV
#include <opencv2/imgproc.hpp>
#endif

namespace auxft {
namespace {

void expect_values(const Tensor& t, const Shape& shape, const std::vector<double>& expected, double tol) {
  ASSERT_EQ(t.shape(), shape);
  const std::vector<double> v = t.to_vector();
  ASSERT_EQ(v.size(), expected.size());
  for (size_t i = 0; i < v.size(); ++i) EXPECT_NEAR(v[i], expected[i], tol) << "element " << i;
}

// Runs the check in float64 (exact arithmetic on these dyadic numbers) and float32.
template <typename F>
void expect_both_dtypes(const std::vector<double>& in, const Shape& in_shape, F op, const Shape& out_shape,
                        const std::vector<double>& expected) {
  expect_values(op(Tensor::from_vector(in, in_shape, DType::f64)), out_shape, expected, 1e-12);
  expect_values(op(Tensor::from_vector(in, in_shape, DType::f32)), out_shape, expected, 1e-5);
}

// ---- (a) hand-computed ------------------------------------------------------

TEST(InterpolateForward, area_by_hand) {
  // W 5 -> 3: windows [floor(5i/3), ceil(5(i+1)/3)) = [0,2), [1,4), [3,5)
  //   -> (1+2)/2 = 1.5, (2+3+4)/3 = 3, (4+5)/2 = 4.5 (overlapping windows).
  expect_both_dtypes({1, 2, 3, 4, 5}, {1, 1, 1, 5}, [](const Tensor& x) { return interpolate_area(x, {1, 3}); },
                     {1, 1, 1, 3}, {1.5, 3, 4.5});
  // W 2 -> 3 (upsampling): [0, ceil(2/3)=1), [floor(2/3)=0, ceil(4/3)=2), [floor(4/3)=1, 2)
  //   -> 10, (10+20)/2 = 15, 20.
  expect_both_dtypes({10, 20}, {1, 1, 1, 2}, [](const Tensor& x) { return interpolate_area(x, {1, 3}); },
                     {1, 1, 1, 3}, {10, 15, 20});
  // 4x4 -> 2x2: 2x2 block means of 0..15: (0+1+4+5)/4 = 2.5, 4.5, 10.5, 12.5.
  std::vector<double> ramp(16);
  for (int i = 0; i < 16; ++i) ramp[i] = i;
  expect_both_dtypes(ramp, {1, 1, 4, 4}, [](const Tensor& x) { return interpolate_area(x, {2, 2}); },
                     {1, 1, 2, 2}, {2.5, 4.5, 10.5, 12.5});
  // 4x4 -> 1x1: the mean, 7.5.
  expect_both_dtypes(ramp, {1, 1, 4, 4}, [](const Tensor& x) { return interpolate_area(x, {1, 1}); },
                     {1, 1, 1, 1}, {7.5});
}

TEST(InterpolateForward, bilinear_align_corners_by_hand) {
  // W 3 -> 5, step (3-1)/(5-1) = 0.5: src 0, 0.5, 1, 1.5, 2 on x = [0, 10, 40]
  //   -> 0, 5, 10, 25, 40.
  expect_both_dtypes({0, 10, 40}, {1, 1, 1, 3},
                     [](const Tensor& x) { return interpolate_bilinear(x, {1, 5}, true); }, {1, 1, 1, 5},
                     {0, 5, 10, 25, 40});
  // 2x2 [[0,2],[4,6]] -> 3x3: corners kept, midpoints averaged.
  expect_both_dtypes({0, 2, 4, 6}, {1, 1, 2, 2},
                     [](const Tensor& x) { return interpolate_bilinear(x, {3, 3}, true); }, {1, 1, 3, 3},
                     {0, 1, 2, 2, 3, 4, 4, 5, 6});
  // W 3 -> 1: src = 0 (step 0 when Out == 1) -> x[0] = 7.
  expect_both_dtypes({7, 8, 9}, {1, 1, 1, 3},
                     [](const Tensor& x) { return interpolate_bilinear(x, {1, 1}, true); }, {1, 1, 1, 1}, {7});
}

TEST(InterpolateForward, bilinear_half_pixel_by_hand) {
  // W 3 -> 5, step 3/5 = 0.6, src = (d + 0.5) * 0.6 - 0.5 = -0.2, 0.4, 1.0, 1.6, 2.2
  //   d0: -0.2 clamps to 0 -> 0;  d1: 0 + 0.4*10 = 4;  d2: 10;
  //   d3: 10 + 0.6*30 = 28;  d4: i0 = 2 = In-1, upper tap folds onto it -> 40.
  expect_both_dtypes({0, 10, 40}, {1, 1, 1, 3},
                     [](const Tensor& x) { return interpolate_bilinear(x, {1, 5}, false); }, {1, 1, 1, 5},
                     {0, 4, 10, 28, 40});
  // W 4 -> 2 on [0, 10, 20, 40]: step 2, src 0.5, 2.5 -> 5, 30 (no antialias).
  expect_both_dtypes({0, 10, 20, 40}, {1, 1, 1, 4},
                     [](const Tensor& x) { return interpolate_bilinear(x, {1, 2}, false); }, {1, 1, 1, 2},
                     {5, 30});
}

// Keys weights used below (A = -0.75; c1(z) = (1.25 z - 2.25) z^2 + 1,
// c2(z) = -0.75 (z^3 - 5 z^2 + 8 z - 4)):
//   t = 0.5 : c2(1.5) = -0.09375,   c1(0.5)  = 0.59375
//   t = 0.25: c2(1.25) = -0.10546875, c1(0.25) = 0.87890625,
//             c1(0.75) = 0.26171875,  c2(1.75) = -0.03515625
//   (each set of 4 sums to 1), and at t = 0 the weights are (0, 1, 0, 0).
TEST(InterpolateForward, bicubic_align_corners_by_hand) {
  // W 3 -> 5 on x = [0, 10, 40], src 0, 0.5, 1, 1.5, 2 (integers reproduce x).
  //   src 0.5: taps -1,0,1,2 -> clamp 0,0,1,2, weights (-0.09375, 0.59375, 0.59375, -0.09375):
  //            10*0.59375 - 40*0.09375 = 5.9375 - 3.75 = 2.1875
  //   src 1.5: taps 0,1,2,3 -> 0,1,2,2: 10*0.59375 + 40*0.59375 - 40*0.09375 = 25.9375
  expect_both_dtypes({0, 10, 40}, {1, 1, 1, 3},
                     [](const Tensor& x) { return interpolate_bicubic(x, {1, 5}, true); }, {1, 1, 1, 5},
                     {0, 2.1875, 10, 25.9375, 40});
}

TEST(InterpolateForward, bicubic_half_pixel_by_hand) {
  // W 2 -> 4 on x = [0, 8], step 0.5, src = -0.25, 0.25, 0.75, 1.25 (NOT clamped).
  //   d0: floor -1, t 0.75, taps -2..1 -> 0,0,0,1, w (c2(1.75), c1(0.75), c1(0.25), c2(1.25))
  //       = 8 * -0.10546875 = -0.84375   (undershoot: clamping src to 0 would give 0)
  //   d1: i 0, t 0.25, taps -1..2 -> 0,0,1,1, w (c2(1.25), c1(0.25), c1(0.75), c2(1.75))
  //       = 8 * (0.26171875 - 0.03515625) = 1.8125
  //   d2: i 0, t 0.75 -> 8 * (0.87890625 - 0.10546875) = 6.1875
  //   d3: i 1, t 0.25, taps 0..3 -> 0,1,1,1 -> 8 * (0.87890625 + 0.26171875 - 0.03515625) = 8.84375
  //   (mirror symmetry: d0 + d3 = d1 + d2 = 8).
  expect_both_dtypes({0, 8}, {1, 1, 1, 2}, [](const Tensor& x) { return interpolate_bicubic(x, {1, 4}, false); },
                     {1, 1, 1, 4}, {-0.84375, 1.8125, 6.1875, 8.84375});
  // The same along H, with W = 1 -> 1 the identity: a separable op treats both axes alike.
  expect_both_dtypes({0, 8}, {1, 1, 2, 1}, [](const Tensor& x) { return interpolate_bicubic(x, {4, 1}, false); },
                     {1, 1, 4, 1}, {-0.84375, 1.8125, 6.1875, 8.84375});
}

TEST(InterpolateForward, dispatcher_and_planes_independent) {
  Generator g(5);
  Tensor x = Tensor::randn({2, 3, 5, 4}, g, DType::f64);
  Tensor y = interpolate(x, {7, 3}, InterpMode::bicubic, true);
  EXPECT_EQ(y.to_vector(), interpolate_bicubic(x, {7, 3}, true).to_vector());
  EXPECT_EQ(interpolate(x, {7, 3}, InterpMode::area, true).to_vector(), interpolate_area(x, {7, 3}).to_vector());
  // Plane (1, 2) alone gives the same values as inside the batch.
  Tensor p = narrow(narrow(x, 0, 1, 1), 1, 2, 1);
  Tensor yp = interpolate_bicubic(p, {7, 3}, true);
  EXPECT_EQ(yp.to_vector(), narrow(narrow(y, 0, 1, 1), 1, 2, 1).to_vector());
}

// ---- (b) OpenCV --------------------------------------------------------------
#ifdef AUXFT_HAVE_OPENCV

// Max |ours - cv::resize| over a random single-channel float32 image.
double max_diff_vs_opencv(int64_t h, int64_t w, int64_t oh, int64_t ow, int cv_mode) {
  Generator g(static_cast<uint64_t>(h * 1000 + w * 10 + oh));
  Tensor x = Tensor::randn({1, 1, h, w}, g, DType::f32);
  cv::Mat src(static_cast<int>(h), static_cast<int>(w), CV_32F, x.data<float>());
  cv::Mat dst;
  cv::resize(src, dst, cv::Size(static_cast<int>(ow), static_cast<int>(oh)), 0, 0, cv_mode);
  Tensor y = cv_mode == cv::INTER_AREA ? interpolate_area(x, {oh, ow}) : interpolate_bilinear(x, {oh, ow}, false);
  const float* py = y.data<float>();
  double m = 0;
  for (int64_t i = 0; i < oh; ++i)
    for (int64_t j = 0; j < ow; ++j)
      m = std::max(m, std::abs(static_cast<double>(dst.at<float>(static_cast<int>(i), static_cast<int>(j))) -
                               static_cast<double>(py[i * ow + j])));
  return m;
}

TEST(InterpolateForward, bilinear_half_pixel_matches_opencv_inter_linear) {
  // Both use half-pixel centres, clamp the source coordinate at the first cell
  // and replicate the last cell, and neither antialiases, so they agree for
  // up- and downsampling (inputs ~N(0,1), float32 arithmetic on both sides).
  // OpenCV rounds each source coordinate to float, so where it is large and
  // the step inexact (37 -> 48) it is ~7e-6 off the exact value; ours stays
  // within ~3e-7 of torch's float64 (see matches_torch_reference).
  struct S { int64_t h, w, oh, ow; };
  for (S s : {S{21, 21, 48, 48}, S{42, 42, 48, 48}, S{37, 37, 48, 48}, S{5, 7, 13, 11}, S{3, 4, 8, 9},
              S{84, 84, 48, 48}, S{9, 9, 4, 4}, S{17, 13, 5, 6}, S{10, 10, 7, 7}, S{8, 8, 4, 4}})
    EXPECT_LE(max_diff_vs_opencv(s.h, s.w, s.oh, s.ow, cv::INTER_LINEAR), 1e-5)
        << s.h << "x" << s.w << " -> " << s.oh << "x" << s.ow;
}

TEST(InterpolateForward, area_matches_opencv_inter_area_integer_factors) {
  // Integer down-factors: both are plain box means; integer up-factors: both
  // repeat cells. Non-integer factors differ (measured max |diff| 0.96 for
  // 84 -> 48, 1.5 for 21 -> 48 on N(0,1) inputs): OpenCV weights partially
  // covered cells by the covered fraction (and is bilinear-like when
  // upsampling), torch averages whole overlapping windows.
  // See docs/derivations/interpolate.md.
  struct S { int64_t h, w, oh, ow; };
  for (S s : {S{8, 8, 4, 4}, S{84, 84, 42, 42}, S{48, 48, 16, 16}, S{12, 9, 4, 3}, S{96, 96, 48, 48},
              S{4, 4, 8, 8}, S{3, 5, 9, 10}})
    EXPECT_LE(max_diff_vs_opencv(s.h, s.w, s.oh, s.ow, cv::INTER_AREA), 1e-5)
        << s.h << "x" << s.w << " -> " << s.oh << "x" << s.ow;
}

#endif  // AUXFT_HAVE_OPENCV

// ---- (c) torch 1.13 ----------------------------------------------------------

struct RefCase {
  std::string name, mode;
  int align = -1;
  int64_t oh = 0, ow = 0;
  double sh = 0, sw = 0;
};

Tensor run_case(const RefCase& c, const Tensor& x) {
  if (c.mode == "area") return interpolate_area(x, {c.oh, c.ow});
  if (c.mode == "bilinear") return interpolate_bilinear(x, {c.oh, c.ow}, c.align == 1);
  if (c.sh > 0) return interp::interpolate_bicubic_scale_factor(x, {c.sh, c.sw}, c.align == 1);
  return interpolate_bicubic(x, {c.oh, c.ow}, c.align == 1);
}

// max over elements of |a - b| / max(1, |b|)
double max_rel_err(const Tensor& a, const Tensor& b) {
  const std::vector<double> va = a.to_vector(), vb = b.to_vector();
  double m = 0;
  for (size_t i = 0; i < va.size(); ++i) m = std::max(m, std::abs(va[i] - vb[i]) / std::max(1.0, std::abs(vb[i])));
  return m;
}

TEST(InterpolateForward, matches_torch_reference) {
  // Cached in the build tree; a failing script throws with its command (a test failure).
  const std::string dir = testing::reference_dir("tests/ops/ref/interpolate_ref.py");
  std::ifstream manifest(dir + "/manifest.txt");
  ASSERT_TRUE(manifest.good()) << dir;
  std::string line;
  int cases = 0;
  double worst64 = 0, worst32 = 0;
  while (std::getline(manifest, line)) {
    std::istringstream in(line);
    RefCase c;
    ASSERT_TRUE(in >> c.name >> c.mode >> c.align >> c.oh >> c.ow >> c.sh >> c.sw) << line;
    const Tensor x = load_npy(dir + "/x_" + c.name + ".npy");
    const Tensor y = load_npy(dir + "/y_" + c.name + ".npy");
    ASSERT_EQ(x.dtype(), DType::f64) << c.name;
    const Tensor y64 = run_case(c, x);
    ASSERT_EQ(y64.shape(), y.shape()) << c.name;
    const double e64 = max_rel_err(y64, y);
    EXPECT_LE(e64, 1e-12) << c.name << " (float64)";
    // float32: our float path against torch's float64 values. (torch's own
    // float32 path is up to ~9e-6 off them with align_corners=True, because it
    // computes the source coordinates in float; ours computes them in double.)
    const double e32 = max_rel_err(run_case(c, x.to(DType::f32)), y);
    EXPECT_LE(e32, 1e-5) << c.name << " (float32)";
    worst64 = std::max(worst64, e64);
    worst32 = std::max(worst32, e32);
    ++cases;
  }
  EXPECT_EQ(cases, 55) << "the reference script's case list changed";
  std::printf("interpolate vs torch 1.13: %d cases, max rel err f64 %.2e, f32 %.2e\n", cases, worst64, worst32);
}

}  // namespace
}  // namespace auxft
