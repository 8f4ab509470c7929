// The error float16 oracle caches add to the distillation target (issue 11
// item 6, docs/reference-differences.md): the cached built-in oracle map of
// a fixture image against the same oracle recomputed in float32 (the
// reference's teacher runs in fp32 every step; online targets do too).
// float16 rounds to nearest with 11 significant bits, so a normal value is
// off by at most 2^-11 relative; values below 2^-14 (subnormals) by at most
// 2^-25 absolute.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/ops/ops.h"
#include "oracle/oracle.h"
#include "oracle/oracle_cache.h"
#include "tests/train/train_fixture.h"

namespace auxft::train {
namespace {

TEST(CachedTargetPrecision, Float16CacheIsWithinHalfPrecisionOfTheFloat32Oracle) {
  const testing::TrainerFixture& f = testing::trainer_fixture(4);
  const oracle::OracleCache cache = oracle::OracleCache::open(f.cache);
  auto builtin = oracle::make_oracle("builtin");
  const auto images = oracle::plan_cache_images(f.yaml, {"train"});
  ASSERT_FALSE(images.empty());
  const oracle::CacheImageLoader load = oracle::default_cache_loader(cache.config());
  double max_rel = 0, sum_rel = 0, max_abs_small = 0;
  int64_t normal = 0, total = 0;
  for (const oracle::CacheImage& img : images) {
    const std::vector<double> exact = builtin->compute(unsqueeze(load(img), 0)).to_vector();
    const std::vector<double> cached = cache.get(img.path).to_vector();
    ASSERT_EQ(exact.size(), cached.size());
    for (size_t i = 0; i < exact.size(); ++i) {
      const double err = std::abs(cached[i] - exact[i]);
      ++total;
      if (std::abs(exact[i]) >= std::ldexp(1.0, -14)) {
        const double rel = err / std::abs(exact[i]);
        max_rel = std::max(max_rel, rel);
        sum_rel += rel;
        ++normal;
      } else {
        max_abs_small = std::max(max_abs_small, err);
      }
    }
  }
  std::printf("float16 cache vs float32 builtin oracle: %lld values (%lld normal): relative error max %.3g, mean "
              "%.3g; below 2^-14: max absolute %.3g\n",
              static_cast<long long>(total), static_cast<long long>(normal), max_rel, sum_rel / normal, max_abs_small);
  ASSERT_GT(normal, total / 2);
  EXPECT_LE(max_rel, std::ldexp(1.0, -11));
  EXPECT_LE(max_abs_small, std::ldexp(1.0, -25));
  EXPECT_GT(max_rel, 0.0);  // the cache does round: the measurement is of something
}

}  // namespace
}  // namespace auxft::train
