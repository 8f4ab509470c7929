// Tensor basics: views, copies, broadcasting of fill, npy round trip, RNG.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>

#include "core/allocator.h"
#include "core/npy.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "tests/support/temp_dirs.h"

namespace auxft {
namespace {

TEST(Tensor, contiguous_strides_and_views) {
  Tensor x = Tensor::from_vector({0, 1, 2, 3, 4, 5}, {2, 3});
  EXPECT_EQ(x.strides(), (Shape{3, 1}));
  Tensor t = transpose(x, 0, 1);
  EXPECT_FALSE(t.is_contiguous());
  EXPECT_EQ(t.shape(), (Shape{3, 2}));
  EXPECT_EQ(t.to_vector(), (std::vector<double>{0, 3, 1, 4, 2, 5}));
  Tensor n = narrow(x, 1, 1, 2);
  EXPECT_EQ(n.to_vector(), (std::vector<double>{1, 2, 4, 5}));
  EXPECT_EQ(n.impl().storage, x.impl().storage);  // a view, no copy
  Tensor r = reshape(x, {3, -1});
  EXPECT_EQ(r.impl().storage, x.impl().storage);
  EXPECT_EQ(r.shape(), (Shape{3, 2}));
  Tensor e = expand(Tensor::from_vector({7, 8}, {2, 1}), {2, 3});
  EXPECT_EQ(e.to_vector(), (std::vector<double>{7, 7, 7, 8, 8, 8}));
}

TEST(Tensor, randn_is_reproducible_and_normal) {
  Generator g1(42), g2(42);
  Tensor a = Tensor::randn({10000}, g1), b = Tensor::randn({10000}, g2);
  EXPECT_EQ(a.to_vector(), b.to_vector());
  double m = 0, s = 0;
  for (double v : a.to_vector()) m += v;
  m /= 10000;
  for (double v : a.to_vector()) s += (v - m) * (v - m);
  s = std::sqrt(s / 10000);
  EXPECT_NEAR(m, 0.0, 0.05);
  EXPECT_NEAR(s, 1.0, 0.05);
}

TEST(Tensor, npy_round_trip_and_errors) {
  const std::string path = (auxft::testing::process_temp_dir("auxft_tensor") / "t.npy").string();
  Generator g(1);
  for (DType dt : {DType::f32, DType::f64}) {
    Tensor a = Tensor::randn({2, 3, 5}, g, dt);
    save_npy(path, transpose(a, 0, 2));
    Tensor b = load_npy(path);
    EXPECT_EQ(b.shape(), (Shape{5, 3, 2}));
    EXPECT_EQ(b.dtype(), dt);
    EXPECT_EQ(b.to_vector(), transpose(a, 0, 2).to_vector());
  }
  // Truncate the payload: a clear error naming the file.
  {
    std::ifstream in(path, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size() - 8));
  }
  try {
    load_npy(path);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos);
  }
}

TEST(Allocator, reuses_freed_blocks) {
  const size_t bytes = 3 << 20;
  { Tensor a = Tensor::empty({static_cast<int64_t>(bytes / 4)}); }
  const auto before = allocator_stats();
  { Tensor b = Tensor::empty({static_cast<int64_t>(bytes / 4)}); }
  const auto after = allocator_stats();
  EXPECT_EQ(after.system_allocs, before.system_allocs);
  EXPECT_EQ(after.cache_hits, before.cache_hits + 1);
  EXPECT_GE(allocator_round_size(5000), 5000u);
  EXPECT_LE(allocator_round_size(5000), 5000u * 5 / 4 + 1024);
}

}  // namespace
}  // namespace auxft
