// The caching allocator under AddressSanitizer (core/allocator.h): a tensor
// handed out from the cache has the rest of its rounded block poisoned, and a
// block back in the cache is poisoned whole, so an out-of-bounds read that
// stays inside the block (as fold_batchnorm's read of a 1-element BatchNorm
// tensor did) and a read through a dangling data pointer are reported instead
// of returning stale bytes. Only meaningful in the sanitizer build
// (-DAUXFT_SANITIZE=ON); skipped elsewhere.
#include <gtest/gtest.h>

#include "core/allocator.h"
#include "core/tensor.h"

#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define AUXFT_TEST_ASAN 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__)
#define AUXFT_TEST_ASAN 1
#endif
#ifdef AUXFT_TEST_ASAN
#include <sanitizer/common_interface_defs.h>
#endif

namespace auxft {
namespace {

#ifdef AUXFT_TEST_ASAN
constexpr bool kAsan = true;
#else
constexpr bool kAsan = false;
#endif

float read_float(const float* p) {
  volatile float v = *p;
  return v;
}

// The death tests match ASan's report on stderr: send it there even where ASAN_OPTIONS
// names a log_path (scripts/test_sanitize.sh), so an expected death leaves no report file.
float read_float_expecting_report(const float* p) {
#ifdef AUXFT_TEST_ASAN
  __sanitizer_set_report_fd(reinterpret_cast<void*>(2));
#endif
  return read_float(p);
}

TEST(AllocatorPoison, ReadPastACachedTensorIsCaught) {
  if (!kAsan) GTEST_SKIP() << "not an AddressSanitizer build";
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  { Tensor warm = Tensor::zeros({100}); }  // leaves a 512-byte block in the cache
  const size_t hits = allocator_stats().cache_hits;
  const Tensor one = Tensor::full({1}, 2.0);  // same size class: handed out from the cache
  ASSERT_GT(allocator_stats().cache_hits, hits) << "the tensor should come from the cache";
  const float* p = one.data<float>();
  EXPECT_EQ(read_float(p), 2.0f);
  EXPECT_DEATH(read_float_expecting_report(p + 1), "use-after-poison");
  EXPECT_DEATH(read_float_expecting_report(p + 100), "use-after-poison");
}

TEST(AllocatorPoison, ReadOfABlockBackInTheCacheIsCaught) {
  if (!kAsan) GTEST_SKIP() << "not an AddressSanitizer build";
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  const float* dangling = nullptr;
  {
    const Tensor t = Tensor::full({16}, 1.0);
    dangling = t.data<float>();
    EXPECT_EQ(read_float(dangling), 1.0f);
  }
  EXPECT_DEATH(read_float_expecting_report(dangling), "use-after-poison");
}

TEST(AllocatorPoison, ReleasedAndReusedBlocksAreUsableAgain) {
  // Unpoisoning on hand-out: a block reused for a larger tensor of the same
  // class is readable over the whole new size, and release_cached() frees
  // poisoned blocks without a report.
  { Tensor t = Tensor::zeros({8}); }
  const Tensor big = Tensor::full({120}, 3.0);
  const float* p = big.data<float>();
  for (int64_t i = 0; i < big.numel(); ++i) ASSERT_EQ(read_float(p + i), 3.0f) << i;
  { Tensor t = Tensor::zeros({8}); }
  release_cached();
  EXPECT_EQ(allocator_stats().bytes_cached, 0u);
}

}  // namespace
}  // namespace auxft
