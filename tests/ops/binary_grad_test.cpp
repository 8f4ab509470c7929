// Gradient checks: add, sub, mul, div with and without broadcasting.
#include <gtest/gtest.h>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("add");
AUXFT_GRADCHECK_COVERS("sub");
AUXFT_GRADCHECK_COVERS("mul");
AUXFT_GRADCHECK_COVERS("div");

// Shape pairs: equal, trailing broadcast, size-1 stretch both ways, scalar.
const std::vector<std::pair<Shape, Shape>> kPairs = {
    {{3, 5}, {3, 5}}, {{2, 3, 4}, {4}}, {{2, 1, 5}, {1, 3, 1}}, {{1, 3, 1, 1}, {2, 3, 3, 5}}, {{7}, {}},
};

template <typename F>
void check_binary(const char* name, F op, bool positive_rhs) {
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const auto& [sa, sb] = kPairs[seed % kPairs.size()];
    Tensor a = rand_leaf(sa, seed);
    Tensor b = positive_rhs ? rand_leaf(sb, seed + 100, 0.5, 2.0) : rand_leaf(sb, seed + 100);
    EXPECT_GRADCHECK(gradcheck1(name, [&](const std::vector<Tensor>& x) { return op(x[0], x[1]); },
                                {a, b}, seed));
  }
}

TEST(Gradcheck, add) { check_binary("add", [](auto& a, auto& b) { return add(a, b); }, false); }
TEST(Gradcheck, sub) { check_binary("sub", [](auto& a, auto& b) { return sub(a, b); }, false); }
TEST(Gradcheck, mul) { check_binary("mul", [](auto& a, auto& b) { return mul(a, b); }, false); }
TEST(Gradcheck, div) { check_binary("div", [](auto& a, auto& b) { return div(a, b); }, true); }

TEST(Gradcheck, mul_noncontiguous_input) {
  Tensor a = rand_leaf({4, 3}, 11), b = rand_leaf({3, 4}, 12);
  EXPECT_GRADCHECK(gradcheck1(
      "mul(permuted)", [](const std::vector<Tensor>& x) { return mul(transpose(x[0], 0, 1), x[1]); },
      {a, b}, 11));
}

TEST(Gradcheck, same_input_twice_accumulates) {
  Tensor a = rand_leaf({2, 3}, 5);
  EXPECT_GRADCHECK(gradcheck1("mul(x,x)+x", [](const std::vector<Tensor>& x) { return add(mul(x[0], x[0]), x[0]); },
                              {a}, 5));
}

TEST(ShapeErrors, binary_names_op_and_shapes) {
  Tensor a = Tensor::zeros({2, 3}), b = Tensor::zeros({4, 3});
  try {
    add(a, b);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "add: shapes [2, 3] and [4, 3] do not broadcast");
  }
  EXPECT_THROW(mul(Tensor::zeros({2}), Tensor::zeros({2}, DType::f64)), std::invalid_argument);
}

}  // namespace
}  // namespace auxft
