// Gradient checks: concat along every dim (first, middle, last, negative),
// 2-3 inputs of different sizes along dim, the same tensor twice
// (contributions add), a non-contiguous input, and YOLOv8's channel concat.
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

AUXFT_GRADCHECK_COVERS("concat");

using WorstError = testing::WorstErrors;

Tensor concat_leaves(const std::vector<Tensor>& v, int64_t dim) { return concat(v, dim); }

TEST(Gradcheck, concat) {
  WorstError worst{"concat"};
  const std::vector<int64_t> dims = {0, 1, 2, -1};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const int64_t dim = dims[seed % dims.size()];
    const int64_t d = dim < 0 ? dim + 3 : dim;
    const int64_t k = 2 + seed % 2;  // 2 or 3 inputs
    std::vector<Tensor> leaves;
    for (int64_t i = 0; i < k; ++i) {
      Shape s = {2, 3, 3};
      s[d] = 1 + (i + static_cast<int64_t>(seed)) % 3;  // sizes 1..3 along dim
      leaves.push_back(rand_leaf(s, seed * 10 + i));
    }
    worst.add(gradcheck1("concat", [&](const std::vector<Tensor>& v) { return concat_leaves(v, dim); },
                         leaves, seed));
  }
}

// concat({x, y, x}): x's gradient is the sum of its two slices.
TEST(Gradcheck, concat_same_input_twice) {
  WorstError worst{"concat_same_input_twice"};
  for (uint64_t seed : {1, 2}) {
    Tensor x = rand_leaf({2, 2, 3}, seed), y = rand_leaf({2, 1, 3}, seed + 9);
    worst.add(gradcheck1("concat(x,y,x)", [](const std::vector<Tensor>& v) {
      return concat({v[0], v[1], v[0]}, 1);
    }, {x, y}, seed));
  }
}

// A transposed input and an expanded (stride-0) one.
TEST(Gradcheck, concat_noncontiguous) {
  WorstError worst{"concat_noncontiguous"};
  for (uint64_t seed : {1, 2}) {
    Tensor a = rand_leaf({3, 2}, seed), b = rand_leaf({1, 3}, seed + 9);
    worst.add(gradcheck1("concat(transposed, expanded)", [](const std::vector<Tensor>& v) {
      return concat({transpose(v[0], 0, 1), expand(v[1], {4, 3})}, 0);
    }, {a, b}, seed));
  }
}

// YOLOv8: channel concat of NCHW maps (C2f, neck), N = 2, fast mode.
TEST(Gradcheck, concat_channels_nchw) {
  WorstError worst{"concat_channels_nchw"};
  for (uint64_t seed : {1, 2}) {
    Tensor a = rand_leaf({2, 3, 5, 5}, seed), b = rand_leaf({2, 2, 5, 5}, seed + 9);
    worst.add(gradcheck1("concat(NCHW, dim 1)", [](const std::vector<Tensor>& v) {
      return concat({v[0], v[1]}, 1);
    }, {a, b}, seed));
  }
}

TEST(ShapeErrors, concat_names_op_and_shapes) {
  auto expect_msg = [](auto&& fn, const std::vector<std::string>& parts) {
    try {
      fn();
      ADD_FAILURE() << "no exception";
    } catch (const std::invalid_argument& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind("concat: ", 0), 0u) << m;
      for (const auto& p : parts) EXPECT_NE(m.find(p), std::string::npos) << m << " lacks " << p;
    }
  };
  const Tensor a = Tensor::zeros({2, 3, 4});
  expect_msg([&] { concat({a, Tensor::zeros({2, 3, 5})}, 1); }, {"[2, 3, 5]", "[2, 3, 4]", "dim 1"});
  expect_msg([&] { concat({a, Tensor::zeros({2, 3})}, 0); }, {"[2, 3]", "[2, 3, 4]"});
  expect_msg([&] { concat({a, Tensor::zeros({2, 3, 4}, DType::f64)}, 0); }, {"float64", "float32"});
  expect_msg([&] { concat({}, 0); }, {"at least one"});
  expect_msg([&] { concat({a}, 3); }, {"dim 3"});
}

}  // namespace
}  // namespace auxft
