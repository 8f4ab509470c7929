// The exact mirror of built-in oracle targets (oracle/builtin_mirror.h): the
// mirrored target of an image equals the oracle of the mirrored image, both
// from float32 features and through the float16 cache (the loader's hook),
// and a wrong orientation-bin permutation (or none, the plain flip of the map
// that was used before) is far from it.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "core/ops/ops.h"
#include "data/transforms.h"
#include "data/yolo_dataset.h"
#include "oracle/builtin_mirror.h"
#include "oracle/oracle_targets.h"
#include "tests/oracle/oracle_cache_fixture.h"

namespace auxft::oracle {
namespace {

using namespace testing;  // Fixture, fresh_dir (tests/oracle/oracle_cache_fixture.h)

// ||a - b|| / ||b|| over all elements.
double relative_error(const Tensor& a, const Tensor& b) {
  const std::vector<double> x = a.to_vector(), y = b.to_vector();
  EXPECT_EQ(x.size(), y.size());
  double num = 0, den = 0;
  for (size_t i = 0; i < x.size() && i < y.size(); ++i) num += (x[i] - y[i]) * (x[i] - y[i]), den += y[i] * y[i];
  return std::sqrt(num / den);
}

// A 2 x 3 x 56 x 84 batch of oriented stripes with noise: the orientation
// histograms are far from symmetric, so a wrong mirror shows.
Tensor striped_batch() {
  Generator g(5);
  Tensor x = Tensor::empty({2, 3, 56, 84});
  float* p = x.data<float>();
  for (int64_t b = 0; b < 2; ++b)
    for (int64_t c = 0; c < 3; ++c)
      for (int64_t y = 0; y < 56; ++y)
        for (int64_t col = 0; col < 84; ++col)
          *p++ = static_cast<float>(0.5 + 0.35 * std::sin(0.4 * col + (0.7 + 0.3 * b) * y + c) + 0.1 * g.uniform());
  return x;
}

std::vector<int> identity_permutation() {
  std::vector<int> p(BuiltinOracle::kRaw);
  for (int i = 0; i < BuiltinOracle::kRaw; ++i) p[i] = i;
  return p;
}

constexpr int kL = static_cast<int>(BuiltinOracle::kLocal);
constexpr int kOri1 = BuiltinOracle::kOriFirst, kOri2 = BuiltinOracle::kOri2First;

// Orientation bin k -> 8-k (mod 8) instead of 7-k: off by one bin.
std::vector<int> off_by_one_permutation() {
  std::vector<int> p = identity_permutation();
  for (int first : {kOri1, kOri2, kOri1 + kL, kOri2 + kL})
    for (int k = 0; k < 8; ++k) p[first + k] = first + (8 - k) % 8;
  return p;
}

// Only the fine-scale histogram mirrored: the coarse one is left as it is.
std::vector<int> fine_scale_only_permutation() {
  std::vector<int> p = identity_permutation();
  for (int first : {kOri1, kOri1 + kL})
    for (int k = 0; k < 8; ++k) p[first + k] = first + 7 - k;
  return p;
}

TEST(BuiltinMirror, PermutationSwapsOrientationBinsOnly) {
  const std::vector<int> p = builtin_mirror_permutation();
  ASSERT_EQ(p.size(), 106u);
  int moved = 0;
  for (int i = 0; i < 106; ++i) {
    moved += p[i] != i;
    EXPECT_EQ(p[p[i]], i) << i;  // an involution
  }
  EXPECT_EQ(moved, 32);  // two 8-bin histograms, local and context
  EXPECT_EQ(p[22], 29);
  EXPECT_EQ(p[25], 26);
  EXPECT_EQ(p[30], 37);
  EXPECT_EQ(p[53 + 22], 53 + 29);
  EXPECT_EQ(p[53 + 30 + 3], 53 + 30 + 4);
}

TEST(BuiltinMirror, MirroredTargetIsTheOracleOfTheMirroredImage) {
  BuiltinOracle oracle;
  const Tensor x = striped_batch();
  const Tensor target = oracle.compute(x);
  const Tensor want = oracle.compute(data::hflip_target(x));  // hflip_target mirrors any [B, C, h, w]
  const double exact = relative_error(builtin_mirror().mirror(target), want);
  const double plain = relative_error(data::hflip_target(target), want);
  const double off_by_one = relative_error(BuiltinMirror(oracle.projection(), off_by_one_permutation()).mirror(target), want);
  const double fine_only =
      relative_error(BuiltinMirror(oracle.projection(), fine_scale_only_permutation()).mirror(target), want);
  std::printf("mirror relative error: exact %.3g, plain flip %.3g, bins off by one %.3g, fine scale only %.3g\n", exact,
              plain, off_by_one, fine_only);
  EXPECT_LT(exact, 1e-5);  // float32 rounding
  EXPECT_GT(plain, 1e-2);
  EXPECT_GT(off_by_one, 1e-2);
  EXPECT_GT(fine_only, 1e-2);
  // Mirroring twice gives the target back; a [C, h, w] target mirrors as its batch row.
  EXPECT_LT(relative_error(builtin_mirror().mirror(builtin_mirror().mirror(target)), target), 1e-5);
  const std::vector<double> all = target.to_vector(), mirrored = builtin_mirror().mirror(target).to_vector();
  const size_t half = all.size() / 2;
  const Tensor row0 = Tensor::from_vector(std::vector<double>(all.begin(), all.begin() + half), {384, 4, 6});
  EXPECT_EQ(builtin_mirror().mirror(row0).to_vector(),
            std::vector<double>(mirrored.begin(), mirrored.begin() + half));
}

TEST(BuiltinMirror, IdentityPermutationIsThePlainFlip) {
  BuiltinOracle oracle;
  const Tensor target = oracle.compute(striped_batch());
  EXPECT_LT(relative_error(BuiltinMirror(oracle.projection(), identity_permutation()).mirror(target),
                           data::hflip_target(target)),
            1e-6);
}

TEST(BuiltinMirror, RefusesAWrongShape) {
  try {
    builtin_mirror().mirror(Tensor::zeros({3, 4, 4}));
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("[384, h, w]"), std::string::npos) << e.what();
  }
}

TEST(BuiltinMirror, OnlyThisBuildsBuiltinOracleMirrorsExactly) {
  OracleInfo info = BuiltinOracle().info();
  EXPECT_TRUE(has_exact_mirror(info));
  info.weights_hash = "sha256:0";  // a cache of another version of the built-in oracle
  EXPECT_FALSE(has_exact_mirror(info));
  info = BuiltinOracle().info();
  info.name = "dinov2-vits14";
  EXPECT_FALSE(has_exact_mirror(info));
}

// The loader's hook on a built-in cache: the target it serves for a mirrored
// image vs the oracle of the mirrored canvas. The cache stores float16, so
// the bound is float16's rounding (2^-11 relative per value): the served
// target is as close to it as the cached target of the un-mirrored image is
// to the oracle of that image.
TEST(BuiltinMirror, CachedTargetOfAMirroredImageIsTheOracleOfTheMirroredImage) {
  const fs::path dir = fresh_dir();
  Fixture f(dir, {"train"});
  write_oracle_cache((dir / "cache").string(), f.cfg, f.images, f.oracle, f.opt);
  const auto ds = data::YoloDataset::from_yaml(data::DataYaml::load(f.yaml.string()), "train", {});
  const data::OracleFn hook = make_oracle_targets((dir / "cache").string(), ds, "train", kImgsz);
  const CacheImageLoader load = default_cache_loader(f.cfg);
  double worst_mirror = 0, worst_plain_cache = 0, best_plain_flip = 1e9;
  for (size_t i = 0; i < ds.size(); ++i) {
    const data::Sample& s = ds[i];
    CacheImage ci;
    ci.path = s.image;
    const Tensor canvas = reshape(load(ci), {1, 3, kImgsz, kImgsz});
    const Tensor want = reshape(f.oracle.compute(data::hflip_target(canvas)), {384, 4, 4});
    const Tensor served = hook(static_cast<int64_t>(i), s, true);
    worst_mirror = std::max(worst_mirror, relative_error(served, want));
    worst_plain_cache = std::max(worst_plain_cache, relative_error(hook(static_cast<int64_t>(i), s, false),
                                                                   reshape(f.oracle.compute(canvas), {384, 4, 4})));
    best_plain_flip = std::min(best_plain_flip, relative_error(data::hflip_target(hook(static_cast<int64_t>(i), s, false)), want));
  }
  std::printf("cached: mirrored target error %.3g (un-mirrored cache error %.3g; plain flip %.3g)\n", worst_mirror,
              worst_plain_cache, best_plain_flip);
  EXPECT_LT(worst_mirror, 2.0 * worst_plain_cache);
  EXPECT_LT(worst_mirror, 5e-4);
  EXPECT_GT(best_plain_flip, 1e-2);
}

}  // namespace
}  // namespace auxft::oracle
