// Gradient checks: upsample_nearest2d at scales 1, 2 (YOLOv8) and 3, odd
// sizes, non-contiguous input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;
using testing::GradcheckOptions;
using testing::GradcheckResult;
using testing::rand_int;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("upsample_nearest2d");

GradcheckOptions full_opts() { return testing::full_jacobian_options(40000); }

using ErrLog = testing::WorstErrors;

TEST(Gradcheck, upsample_nearest2d_x2) {
  ErrLog log{"upsample_nearest2d_x2"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    uint64_t s = seed * 53;
    Tensor x = rand_leaf({rand_int(s, 1, 2), rand_int(s, 1, 3), rand_int(s, 1, 5), rand_int(s, 1, 5)}, seed);
    log.add(gradcheck1("upsample x2", [](const std::vector<Tensor>& v) { return upsample_nearest2d(v[0], 2); }, {x},
                       seed, full_opts()));
  }
}

TEST(Gradcheck, upsample_nearest2d_x1_x3) {
  ErrLog log{"upsample_nearest2d_x1_x3"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const int64_t scale = seed % 2 ? 3 : 1;
    Tensor x = rand_leaf({1, 2, 3, 4}, seed);
    log.add(gradcheck1("upsample x1/x3", [scale](const std::vector<Tensor>& v) { return upsample_nearest2d(v[0], scale); },
                       {x}, seed, full_opts()));
  }
}

TEST(Gradcheck, upsample_nearest2d_noncontiguous_input) {
  ErrLog log{"upsample_nearest2d_noncontiguous_input"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = rand_leaf({2, 3, 5, 2}, seed);  // N, H, W, C
    log.add(gradcheck1("upsample permuted", [](const std::vector<Tensor>& v) {
      return upsample_nearest2d(permute(v[0], {0, 3, 1, 2}), 2);
    }, {x}, seed, full_opts()));
  }
}

TEST(Gradcheck, upsample_nearest2d_large) {
  ErrLog log{"upsample_nearest2d_large"};
  GradcheckOptions fast;
  fast.max_full_elements = 0;
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = rand_leaf({2, 24, 11, 13}, seed);
    log.add(gradcheck1("upsample large", [](const std::vector<Tensor>& v) { return upsample_nearest2d(v[0], 2); }, {x},
                       seed, fast));
  }
}

TEST(UpsampleNearest2d, forward_values) {
  Tensor x = Tensor::from_vector({1, 2, 3, 4, 5, 6}, {1, 1, 2, 3}, DType::f64);
  EXPECT_EQ(upsample_nearest2d(x, 2).to_vector(),
            (std::vector<double>{1, 1, 2, 2, 3, 3, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 4, 4, 5, 5, 6, 6}));
}

TEST(ShapeErrors, upsample_nearest2d_names_op_and_shapes) {
  auto msg = [](const Tensor& x, int64_t s) {
    try {
      upsample_nearest2d(x, s);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_EQ(msg(Tensor::zeros({1, 2, 3, 4}), 0), "upsample_nearest2d: scale must be >= 1; got 0 for input [1, 2, 3, 4]");
  EXPECT_EQ(msg(Tensor::zeros({2, 3, 4}), 2), "upsample_nearest2d: expected input (N,C,H,W); got [2, 3, 4]");
}

}  // namespace
}  // namespace auxft
