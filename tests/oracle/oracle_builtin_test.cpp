// The built-in oracle: determinism (threads, batch composition), shapes and
// errors, and the property the personalization stage needs: instances that
// differ only in colour or only in texture get clearly different features,
// while the same scene shifted by a few pixels gets nearly the same ones.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <string>

#include "core/kernels/parallel.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "oracle/oracle.h"
#include "oracle/oracle_builtin.h"

namespace auxft::oracle {
namespace {

constexpr int64_t kS = 224;  // 16 x 16 cells

using Pattern = std::function<bool(double u, double v)>;  // true: colour a, false: colour b

// A fixed cluttered background (seeded blobs and noise) with a disc object
// of radius 70 at (cx, cy) painted with two colours by a pattern in object
// coordinates; (dx, dy) shifts the whole scene.
Tensor scene(const double a[3], const double b[3], const Pattern& pat, double dx = 0, double dy = 0) {
  Tensor img = Tensor::empty({1, 3, kS, kS});
  float* p = img.data<float>();
  Generator g(11);
  std::vector<double> noise(static_cast<size_t>((kS + 16) * (kS + 16)));
  for (auto& n : noise) n = g.uniform(-0.06, 0.06);
  for (int64_t y = 0; y < kS; ++y)
    for (int64_t x = 0; x < kS; ++x) {
      const double sx = x - dx, sy = y - dy;  // scene coordinates
      const int64_t nx = std::clamp<int64_t>(static_cast<int64_t>(std::floor(sx)) + 8, 0, kS + 15);
      const int64_t ny = std::clamp<int64_t>(static_cast<int64_t>(std::floor(sy)) + 8, 0, kS + 15);
      const double n = noise[static_cast<size_t>(ny * (kS + 16) + nx)];
      double rgb[3] = {0.45 + 0.2 * std::sin(sx / 23.0) + n, 0.5 + 0.15 * std::cos(sy / 31.0) + n,
                       0.4 + 0.1 * std::sin((sx + sy) / 17.0) + n};
      const double u = sx - 112, v = sy - 112;
      if (u * u + v * v < 70.0 * 70.0) {
        const double* c = pat(u, v) ? a : b;
        for (int k = 0; k < 3; ++k) rgb[k] = c[k] + 0.5 * n;
      }
      for (int k = 0; k < 3; ++k) p[(k * kS + y) * kS + x] = static_cast<float>(std::clamp(rgb[k], 0.0, 1.0));
    }
  return img;
}

const Pattern kStripes = [](double u, double) { return std::fmod(u + 1000.0, 16.0) < 8.0; };
const Pattern kChecker = [](double u, double v) {
  return (static_cast<int>(std::floor((u + 1000) / 12)) + static_cast<int>(std::floor((v + 1000) / 12))) % 2 == 0;
};

// Mean over the cells well inside the object of |f_x - f_y|, relative to
// the mean |f_y| there.
double object_distance(const Tensor& fx, const Tensor& fy) {
  const int64_t C = fx.size(1), gh = fx.size(2), gw = fx.size(3);
  const float* a = fx.data<float>();
  const float* b = fy.data<float>();
  double num = 0, den = 0;
  for (int64_t r = 0; r < gh; ++r)
    for (int64_t c = 0; c < gw; ++c) {
      const double u = (c + 0.5) * 14 - 112, v = (r + 0.5) * 14 - 112;
      if (u * u + v * v > 45.0 * 45.0) continue;
      double d = 0, n = 0;
      for (int64_t k = 0; k < C; ++k) {
        const int64_t i = (k * gh + r) * gw + c;
        d += (a[i] - b[i]) * (a[i] - b[i]);
        n += b[i] * b[i];
      }
      num += std::sqrt(d);
      den += std::sqrt(n);
    }
  return num / den;
}

const double kRed[3] = {0.85, 0.15, 0.1}, kWhite[3] = {0.92, 0.92, 0.9}, kBlue[3] = {0.1, 0.25, 0.85},
             kGreen[3] = {0.15, 0.7, 0.2};

TEST(BuiltinOracle, InfoAndShape) {
  BuiltinOracle o;
  EXPECT_EQ(o.info().name, "builtin");
  EXPECT_EQ(o.info().channels, 384);
  EXPECT_EQ(o.info().patch, 14);
  EXPECT_EQ(o.info().normalisation, "unit");
  EXPECT_EQ(o.info().weights_hash.rfind("sha256:", 0), 0u);
  EXPECT_EQ(o.info().weights_hash.size(), 7u + 64u);
  EXPECT_EQ(BuiltinOracle().info().weights_hash, o.info().weights_hash);
  EXPECT_EQ(make_oracle("builtin")->info().weights_hash, o.info().weights_hash);
  const Tensor f = o.compute(Tensor::full({2, 3, 28, 42}, 0.5));
  EXPECT_EQ(f.shape(), (Shape{2, 384, 2, 3}));
  EXPECT_EQ(o.descriptors(Tensor::full({1, 3, 28, 42}, 0.5)).shape(), (Shape{1, 106, 2, 3}));
}

TEST(BuiltinOracle, DeterministicAcrossThreadsAndBatches) {
  BuiltinOracle o;
  const Tensor a = scene(kRed, kWhite, kStripes), b = scene(kBlue, kWhite, kChecker);
  const Tensor ab = concat({a, b}, 0);
  const std::vector<double> fa = o.compute(a).to_vector();
  EXPECT_EQ(o.compute(a).to_vector(), fa);
  const Tensor fab = o.compute(ab);
  EXPECT_EQ(narrow(fab, 0, 0, 1).to_vector(), fa);
  EXPECT_EQ(narrow(fab, 0, 1, 1).to_vector(), o.compute(b).to_vector());
  const int threads = num_threads();
  set_num_threads(1);
  const std::vector<double> f1 = o.compute(ab).to_vector();
  set_num_threads(threads);
  EXPECT_EQ(f1, fab.to_vector());
}

TEST(BuiltinOracle, ColourAndTextureChangesDifferWhileShiftsStayClose) {
  BuiltinOracle o;
  const Tensor base = o.compute(scene(kRed, kWhite, kStripes));
  const double shift = object_distance(o.compute(scene(kRed, kWhite, kStripes, 5, 3)), base);
  const double shift7 = object_distance(o.compute(scene(kRed, kWhite, kStripes, 7, 7)), base);
  const double colour = object_distance(o.compute(scene(kBlue, kWhite, kStripes)), base);
  const double colour2 = object_distance(o.compute(scene(kRed, kGreen, kStripes)), base);
  const double texture = object_distance(o.compute(scene(kRed, kWhite, kChecker)), base);
  std::printf("  relative feature distance on the object: shift(5,3) %.3f shift(7,7) %.3f | colour red->blue %.3f "
              "white->green %.3f | stripes->checker %.3f\n",
              shift, shift7, colour, colour2, texture);
  // A shift of half a patch moves the features far less than any change of
  // appearance does.
  EXPECT_LT(shift, 0.25);
  EXPECT_LT(shift7, 0.25);
  EXPECT_GT(colour, 3.0 * shift7);
  EXPECT_GT(colour2, 3.0 * shift7);
  EXPECT_GT(texture, 1.5 * shift7);
}

// The whole image under a global gain (darker and brighter light, with the
// clipping to [0, 1]).
Tensor with_gain(const Tensor& img, double gain) {
  Tensor out = img.contiguous_copy();
  for (float* p = out.data<float>(); p != out.data<float>() + out.numel(); ++p)
    *p = static_cast<float>(std::min(1.0, *p * gain));
  return out;
}

Pattern stripes_of_period(double period) {
  return [period](double u, double) { return std::fmod(u + 1000.0, period) < period / 2; };
}

// Version 2 divides the colour and texture descriptors by the cell's mean
// intensity: a darker or brighter copy of the scene stays far closer to it
// than a change of texture does (without the division: 0.40 for gain 0.4).
TEST(BuiltinOracle, GlobalGainMovesFeaturesLessThanTexture) {
  BuiltinOracle o;
  const Tensor img = scene(kRed, kWhite, kStripes);
  const Tensor base = o.compute(img);
  const double shift7 = object_distance(o.compute(scene(kRed, kWhite, kStripes, 7, 7)), base);
  const double dark = object_distance(o.compute(with_gain(img, 0.4)), base);
  const double light = object_distance(o.compute(with_gain(img, 1.08)), base);
  const double texture = object_distance(o.compute(scene(kRed, kWhite, kChecker)), base);
  std::printf("  relative feature distance: gain 0.4 %.3f gain 1.08 %.3f | shift(7,7) %.3f | stripes->checker %.3f\n",
              dark, light, shift7, texture);
  EXPECT_LT(dark, 0.5 * texture);
  EXPECT_LT(light, 0.5 * texture);
}

// Mean over the object's inner cells of local descriptor k (standardised).
double object_descriptor(const Tensor& d, int64_t k) {
  const int64_t gh = d.size(2), gw = d.size(3);
  double sum = 0;
  int count = 0;
  for (int64_t r = 0; r < gh; ++r)
    for (int64_t c = 0; c < gw; ++c) {
      const double u = (c + 0.5) * 14 - 112, v = (r + 0.5) * 14 - 112;
      if (u * u + v * v > 45.0 * 45.0) continue;
      sum += d.data<float>()[(k * gh + r) * gw + c], ++count;
    }
  return sum / count;
}

// The stripe period at the same colours and orientation: finer stripes put
// more of the band energy at the small scale, so the contrast-free band
// ratios (descriptors 41, 42: energy at radius 3 and 6 over radius 12) fall
// as the period grows, and the features move more than under a shift.
TEST(BuiltinOracle, StripePeriodChangesDiffer) {
  BuiltinOracle o;
  const Tensor fine = scene(kRed, kWhite, stripes_of_period(12)), coarse = scene(kRed, kWhite, stripes_of_period(28));
  const Tensor df = o.descriptors(fine), dc = o.descriptors(coarse);
  const double r3f = object_descriptor(df, 41), r3c = object_descriptor(dc, 41);
  const double r6f = object_descriptor(df, 42), r6c = object_descriptor(dc, 42);
  const Tensor base = o.compute(fine);
  const double shift7 = object_distance(o.compute(scene(kRed, kWhite, stripes_of_period(12), 7, 7)), base);
  const double period = object_distance(o.compute(coarse), base);
  std::printf("  band ratio r3 %.2f -> %.2f, r6 %.2f -> %.2f (standardised) | distance period 12 -> 28 %.3f, "
              "shift(7,7) %.3f\n", r3f, r3c, r6f, r6c, period, shift7);
  EXPECT_GT(r3f, r3c + 0.5);
  EXPECT_GT(r6f, r6c + 0.5);
  EXPECT_GT(period, 1.5 * shift7);
}

TEST(ShapeErrors, builtin_oracle_input) {
  BuiltinOracle o;
  try {
    o.compute(Tensor::zeros({1, 3, 30, 28}));
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("oracle builtin"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("[1, 3, 30, 28]"), std::string::npos) << e.what();
  }
  EXPECT_THROW(o.compute(Tensor::zeros({1, 3, 28, 28}, DType::f64)), std::invalid_argument);
  EXPECT_THROW(o.compute(Tensor::zeros({3, 28, 28})), std::invalid_argument);
  EXPECT_THROW(make_oracle("dinov2-vits14"), std::invalid_argument);  // no weights
  EXPECT_THROW(make_oracle("clip"), std::invalid_argument);
}

}  // namespace
}  // namespace auxft::oracle
