// Gradient checks: minimum, maximum (broadcasting), atan.
#include <gtest/gtest.h>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;

AUXFT_GRADCHECK_COVERS("minimum");
AUXFT_GRADCHECK_COVERS("maximum");
AUXFT_GRADCHECK_COVERS("atan");

// Inputs drawn from one distinct-valued pool, so no pair ties (kinks).
std::pair<Tensor, Tensor> distinct_pair(const Shape& sa, const Shape& sb, uint64_t seed) {
  Tensor pool = testing::distinct_leaf({numel_of(sa) + numel_of(sb)}, seed);
  Tensor a = reshape(narrow(pool, 0, 0, numel_of(sa)), sa).contiguous_copy();
  Tensor b = reshape(narrow(pool, 0, numel_of(sa), numel_of(sb)), sb).contiguous_copy();
  return {a, b};
}

const std::vector<std::pair<Shape, Shape>> kPairs = {{{3, 5}, {3, 5}}, {{2, 3, 4}, {4}}, {{2, 1, 5}, {1, 3, 1}}, {{7}, {}}};

TEST(Gradcheck, minimum) {
  for (uint64_t seed : testing::gradcheck_seeds()) {
    auto [a, b] = distinct_pair(kPairs[seed % 4].first, kPairs[seed % 4].second, seed);
    EXPECT_GRADCHECK(gradcheck1("minimum", [](const std::vector<Tensor>& x) { return minimum(x[0], x[1]); }, {a, b}, seed));
  }
}

TEST(Gradcheck, maximum) {
  for (uint64_t seed : testing::gradcheck_seeds()) {
    auto [a, b] = distinct_pair(kPairs[seed % 4].first, kPairs[seed % 4].second, seed);
    EXPECT_GRADCHECK(gradcheck1("maximum", [](const std::vector<Tensor>& x) { return maximum(x[0], x[1]); }, {a, b}, seed));
  }
}

TEST(Gradcheck, atan) {
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = testing::rand_leaf({static_cast<int64_t>(seed % 4 + 2), 3}, seed, -4.0, 4.0);
    EXPECT_GRADCHECK(gradcheck1("atan", [](const std::vector<Tensor>& v) { return atan(v[0]); }, {x}, seed));
  }
}

TEST(MinMax, forward_values_and_tie_rule) {
  Tensor a = Tensor::from_vector({1, 5, 3}, {3}, DType::f64), b = Tensor::from_vector({2, 4, 3}, {3}, DType::f64);
  EXPECT_EQ(minimum(a, b).to_vector(), (std::vector<double>{1, 4, 3}));
  EXPECT_EQ(maximum(a, b).to_vector(), (std::vector<double>{2, 5, 3}));
  a.requires_grad_();
  b.requires_grad_();
  minimum(a, b).backward(Tensor::ones({3}, DType::f64));
  EXPECT_EQ(a.grad().to_vector(), (std::vector<double>{1, 0, 1}));  // tie at index 2 goes to a
  EXPECT_EQ(b.grad().to_vector(), (std::vector<double>{0, 1, 0}));
}

}  // namespace
}  // namespace auxft
