// Gradient checks: layer_norm over the last dim, with and without
// weight/bias, DINOv2's eps 1e-6 and width 384 (fast mode), D = 1, and a
// non-contiguous input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;
using testing::GradcheckResult;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("layer_norm");

using WorstError = testing::WorstErrors;

// Rank 1..3, odd D, D = 1 (output is the bias, gradient wrt x exactly 0).
const std::vector<Shape> kShapes = {{5}, {2, 3}, {3, 1, 4}, {2, 7}, {3, 1}, {4, 2}, {2, 2, 3}, {1, 6}};

TEST(Gradcheck, layer_norm) {
  WorstError worst{"layer_norm"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Shape& s = kShapes[seed % kShapes.size()];
    const int64_t D = s.back();
    // seed % 4: 0 no affine, 1 weight only, 2 bias only, 3 both.
    const bool has_w = seed % 4 == 1 || seed % 4 == 3, has_b = seed % 4 >= 2;
    std::vector<Tensor> leaves = {seed % 2 ? rand_leaf(s, seed, -1.0, 3.0) : rand_leaf(s, seed)};
    if (has_w) leaves.push_back(rand_leaf({D}, seed + 50, 0.5, 1.5));
    if (has_b) leaves.push_back(rand_leaf({D}, seed + 60));
    const double eps = seed % 2 ? 1e-6 : 1e-5;
    worst.add(gradcheck1("layer_norm", [&](const std::vector<Tensor>& v) {
      size_t k = 1;
      Tensor w = has_w ? v[k++] : Tensor();
      Tensor b = has_b ? v[k++] : Tensor();
      return layer_norm(v[0], w, b, eps);
    }, leaves, seed));
  }
}

// x constant: only weight and bias get gradients.
TEST(Gradcheck, layer_norm_params_only) {
  WorstError worst{"layer_norm_params_only"};
  for (uint64_t seed : {1, 2, 3}) {
    Tensor x = rand_leaf({3, 2, 5}, seed);
    Tensor w = rand_leaf({5}, seed + 50, 0.5, 1.5), b = rand_leaf({5}, seed + 60);
    worst.add(gradcheck1("layer_norm(params)", [&](const std::vector<Tensor>& v) {
      return layer_norm(x, v[0], v[1], 1e-6);
    }, {w, b}, seed));
  }
}

// A transposed leaf: the op copies it first.
TEST(Gradcheck, layer_norm_noncontiguous) {
  WorstError worst{"layer_norm_noncontiguous"};
  for (uint64_t seed : {1, 2}) {
    Tensor x = rand_leaf({4, 3}, seed);
    Tensor w = rand_leaf({4}, seed + 50, 0.5, 1.5), b = rand_leaf({4}, seed + 60);
    worst.add(gradcheck1("layer_norm(transposed)", [&](const std::vector<Tensor>& v) {
      return layer_norm(transpose(v[0], 0, 1), v[1], v[2], 1e-6);
    }, {x, w, b}, seed));
  }
}

// DINOv2 ViT-S/14 width (D = 384, eps 1e-6) in fast mode.
TEST(Gradcheck, layer_norm_dinov2_width) {
  WorstError worst{"layer_norm_dinov2_width"};
  for (uint64_t seed : {1, 2}) {
    Tensor x = rand_leaf({3, 384}, seed);
    Tensor w = rand_leaf({384}, seed + 50, 0.5, 1.5), b = rand_leaf({384}, seed + 60);
    auto r = gradcheck1("layer_norm(D=384)", [&](const std::vector<Tensor>& v) {
      return layer_norm(v[0], v[1], v[2], 1e-6);
    }, {x, w, b}, seed);
    EXPECT_TRUE(r.fast_mode);
    worst.add(r);
  }
}

TEST(ShapeErrors, layer_norm_names_op_and_shapes) {
  auto expect_msg = [](auto&& fn, const std::vector<std::string>& parts) {
    try {
      fn();
      ADD_FAILURE() << "no exception";
    } catch (const std::invalid_argument& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind("layer_norm: ", 0), 0u) << m;
      for (const auto& p : parts) EXPECT_NE(m.find(p), std::string::npos) << m << " lacks " << p;
    }
  };
  const Tensor x = Tensor::zeros({2, 5});
  expect_msg([&] { layer_norm(x, Tensor::ones({4}), {}, 1e-6); }, {"weight", "[4]", "[2, 5]"});
  expect_msg([&] { layer_norm(x, {}, Tensor::ones({5}, DType::f64), 1e-6); }, {"bias", "float64", "[2, 5]"});
  expect_msg([&] { layer_norm(Tensor::zeros({}), {}, {}, 1e-6); }, {"[]"});
  expect_msg([&] { layer_norm(Tensor::zeros({3, 0}), {}, {}, 1e-6); }, {"[3, 0]"});
}

}  // namespace
}  // namespace auxft
