// Gradient checks: softmax, log_softmax along every dim (negative dims too),
// permuted inputs, and a Ridders probe with large logits (STYLE R14).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;
using testing::GradcheckResult;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("softmax");
AUXFT_GRADCHECK_COVERS("log_softmax");

using Worst = testing::WorstErrors;

// Shapes of rank 1..4 with odd sizes; the Jacobian is dense along the dim.
const std::vector<Shape> kShapes = {{7}, {3, 5}, {2, 3, 4}, {2, 1, 3, 2}, {1, 4, 3}, {5, 1}, {2, 3, 1, 3}, {3, 2, 5}};

using SoftmaxFn = Tensor (*)(const Tensor&, int64_t);

void check_softmax(const char* name, SoftmaxFn op, double scale, bool ridders) {
  Worst w{name};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Shape& shape = kShapes[seed % kShapes.size()];
    const int64_t rank = static_cast<int64_t>(shape.size());
    // Cycle through the dims, negative on odd seeds.
    int64_t dim = static_cast<int64_t>(seed / 2) % rank;
    if (seed % 2) dim -= rank;
    Tensor x = rand_leaf(shape, seed);
    std::vector<double> v = x.to_vector();
    for (double& e : v) e *= scale;
    testing::GradcheckOptions opt;
    opt.ridders = ridders;
    w.check(gradcheck1(name, [op, dim](const std::vector<Tensor>& in) { return op(in[0], dim); },
                       {Tensor::from_vector(v, shape, DType::f64)}, seed, opt));
  }
}

TEST(Gradcheck, softmax) { check_softmax("softmax", softmax, 2.0, false); }
TEST(Gradcheck, log_softmax) { check_softmax("log_softmax", log_softmax, 2.0, false); }

// Large logits (std 8): outputs near one-hot, the ill-conditioned regime.
TEST(Gradcheck, softmax_large_logits) { check_softmax("softmax(large)", softmax, 8.0, false); }
TEST(Gradcheck, log_softmax_large_logits) { check_softmax("log_softmax(large)", log_softmax, 8.0, false); }

// Second probe with Ridders (R14). Logits of std 3, not 8: Ceres starts
// Ridders at a step of 1e-2 * |x|, and at |x| ~ 20 (step 0.2, against a
// curvature scale of ~1) its extrapolation stops early: for seed 7 it gave
// 8.87e-4 for an entry whose exact value 1 - p = 1.19690e-3 (torch's
// jacobian and our central differences agree).
TEST(Gradcheck, softmax_ridders) { check_softmax("softmax(ridders)", softmax, 3.0, true); }
TEST(Gradcheck, log_softmax_ridders) { check_softmax("log_softmax(ridders)", log_softmax, 3.0, true); }

// Along a dim of a permuted view (non-contiguous input), and the DFL layout
// (B, 4, 16, A) -> transpose -> softmax over the 16 bins.
TEST(Gradcheck, softmax_permuted_input) {
  Worst w{"softmax_permuted_input"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const bool log_out = seed % 2;
    const int64_t dim = static_cast<int64_t>(seed % 3);
    Tensor x = rand_leaf({3, 4, 2}, seed);
    w.check(gradcheck1(log_out ? "log_softmax(permuted)" : "softmax(permuted)",
                       [log_out, dim](const std::vector<Tensor>& in) {
                         Tensor p = permute(in[0], {2, 0, 1});
                         return log_out ? log_softmax(p, dim) : softmax(p, dim);
                       },
                       {x}, seed));
  }
}

TEST(Gradcheck, softmax_dfl_layout) {
  Tensor x = rand_leaf({1, 4, 6, 3}, 5);  // B=1, 4 sides, 6 bins (16 in YOLOv8), A=3
  EXPECT_GRADCHECK(gradcheck1("softmax(dfl)", [](const std::vector<Tensor>& in) {
    return softmax(transpose(in[0], 2, 1), 1);
  }, {x}, 5));
}

TEST(ShapeErrors, softmax_bad_dim_names_op_and_shape) {
  try {
    softmax(Tensor::zeros({2, 3}), 2);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "softmax: dim 2 out of range for shape [2, 3]");
  }
  try {
    log_softmax(Tensor::zeros({2, 3}), -3);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "log_softmax: dim -3 out of range for shape [2, 3]");
  }
}

}  // namespace
}  // namespace auxft
