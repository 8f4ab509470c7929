// Gradient checks: permute, reshape, narrow, contiguous, expand.
#include <gtest/gtest.h>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("permute");
AUXFT_GRADCHECK_COVERS("reshape");
AUXFT_GRADCHECK_COVERS("narrow");
AUXFT_GRADCHECK_COVERS("contiguous");
AUXFT_GRADCHECK_COVERS("expand");

// A view's output feeds mul by a fixed random tensor, so a wrongly placed
// gradient cannot hide behind identical cotangent entries.
Tensor weigh(const Tensor& y, uint64_t seed) { return mul(y, rand_leaf(y.shape(), seed + 999)); }

TEST(Gradcheck, permute) {
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = rand_leaf({2, 3, 4}, seed);
    std::vector<int64_t> p = seed % 2 ? std::vector<int64_t>{2, 0, 1} : std::vector<int64_t>{1, 2, 0};
    EXPECT_GRADCHECK(gradcheck1("permute", [&](const std::vector<Tensor>& v) { return permute(v[0], p); }, {x}, seed));
  }
}

TEST(Gradcheck, reshape) {
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = rand_leaf({3, 4}, seed);
    EXPECT_GRADCHECK(gradcheck1("reshape", [&](const std::vector<Tensor>& v) {
      // reshape of a non-contiguous view copies; of a contiguous one, views.
      Tensor src = seed % 2 ? transpose(v[0], 0, 1) : v[0];
      return weigh(reshape(src, {2, -1, 3}), seed);
    }, {x}, seed));
  }
}

TEST(Gradcheck, narrow) {
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = rand_leaf({3, 5, 2}, seed);
    const int64_t dim = seed % 3, len = dim == 1 ? 3 : 1, start = dim == 1 ? 1 : 1;
    EXPECT_GRADCHECK(gradcheck1("narrow", [&](const std::vector<Tensor>& v) {
      return weigh(narrow(v[0], dim, start, len), seed);
    }, {x}, seed));
  }
}

TEST(Gradcheck, contiguous) {
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = rand_leaf({3, 4, 2}, seed);
    EXPECT_GRADCHECK(gradcheck1("contiguous", [&](const std::vector<Tensor>& v) {
      return contiguous(permute(v[0], {2, 0, 1}));
    }, {x}, seed));
  }
}

TEST(Gradcheck, expand) {
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = rand_leaf({3, 1}, seed);
    EXPECT_GRADCHECK(gradcheck1("expand", [&](const std::vector<Tensor>& v) {
      return weigh(expand(v[0], {2, 3, 4}), seed);
    }, {x}, seed));
  }
}

TEST(ShapeErrors, views_name_op_and_shapes) {
  Tensor x = Tensor::zeros({2, 3});
  EXPECT_THROW(reshape(x, {4, 2}), std::invalid_argument);
  try {
    narrow(x, 1, 2, 2);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("narrow"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("[2, 3]"), std::string::npos);
  }
  EXPECT_THROW(expand(x, {2, 4}), std::invalid_argument);
  EXPECT_THROW(permute(x, {0, 0}), std::invalid_argument);
}

}  // namespace
}  // namespace auxft
