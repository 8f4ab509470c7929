// Gradient checks: sum, mean (dim lists, keepdim, non-contiguous inputs, the
// non-block dims path) and max over one dim; argmax/max tie rules; shape errors.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::distinct_leaf;
using testing::gradcheck1;
using testing::GradcheckResult;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("sum");
AUXFT_GRADCHECK_COVERS("mean");
AUXFT_GRADCHECK_COVERS("max");

using Worst = testing::WorstErrors;

// (shape, dims): all dims, one dim, trailing block, leading block, a negative
// dim, and non-block sets ({0, 2}, {0, 2, 3}: the permuted-copy path).
struct Case {
  Shape shape;
  std::vector<int64_t> dims;
};
const std::vector<Case> kCases = {
    {{3, 4}, {}},          {{2, 3, 4}, {1}},    {{2, 3, 5}, {1, 2}},  {{3, 2, 3}, {0, 1}},
    {{2, 5, 3}, {-1}},     {{2, 3, 2}, {0, 2}}, {{2, 3, 1, 3}, {0, 2, 3}}, {{1, 4, 1, 5}, {3, 0}},
};

using ReduceFn = Tensor (*)(const Tensor&, const std::vector<int64_t>&, bool);

void check_reduce(const char* name, ReduceFn op, bool permuted) {
  Worst w{name};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Case& c = kCases[seed % kCases.size()];
    const bool keepdim = (seed / 2) % 2;
    Shape shape = c.shape;
    if (permuted) std::reverse(shape.begin(), shape.end());  // the view reverses it back
    Tensor x = rand_leaf(shape, seed);
    auto f = [op, &c, keepdim, permuted](const std::vector<Tensor>& in) {
      Tensor v = in[0];
      if (permuted) {
        std::vector<int64_t> p(v.dim());
        for (int64_t i = 0; i < v.dim(); ++i) p[i] = v.dim() - 1 - i;
        v = permute(v, p);
      }
      return op(v, c.dims, keepdim);
    };
    w.check(gradcheck1(name, f, {x}, seed));
  }
}

TEST(Gradcheck, sum) { check_reduce("sum", sum, false); }
TEST(Gradcheck, mean) { check_reduce("mean", mean, false); }
TEST(Gradcheck, sum_permuted_input) { check_reduce("sum(permuted)", sum, true); }
TEST(Gradcheck, mean_permuted_input) { check_reduce("mean(permuted)", mean, true); }

// Long rows (more than one partial-sum chunk): fast mode, as the Jacobian is big.
TEST(Gradcheck, sum_long_row_fast_mode) {
  Tensor x = rand_leaf({2, 20000}, 3);
  testing::GradcheckOptions opt;
  opt.fast_mode_probes = 2;
  auto r = gradcheck1("sum(long rows)", [](const std::vector<Tensor>& in) { return sum(in[0], {1}); }, {x}, 3, opt);
  EXPECT_TRUE(r.fast_mode);
  EXPECT_TRUE(r.ok) << r.report;
  std::printf("[gradcheck] %s", r.report.c_str());
}

// max: distinct values (>= 0.01 apart) so no tie sits within the FD step.
TEST(Gradcheck, max) {
  const std::vector<Shape> shapes = {{5}, {3, 4}, {2, 3, 4}, {2, 1, 5}, {4, 3, 2}, {1, 6}, {3, 2, 2, 2}, {2, 7}};
  Worst w{"max"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Shape& shape = shapes[seed % shapes.size()];
    const int64_t rank = static_cast<int64_t>(shape.size());
    const int64_t dim = seed % 2 ? static_cast<int64_t>(seed % rank) - rank : static_cast<int64_t>(seed % rank);
    const bool keepdim = (seed / 2) % 2;
    w.check(gradcheck1("max", [dim, keepdim](const std::vector<Tensor>& in) { return max(in[0], dim, keepdim); },
                       {distinct_leaf(shape, seed)}, seed));
  }
}

TEST(Gradcheck, max_permuted_input) {
  Worst w{"max_permuted_input"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const int64_t dim = static_cast<int64_t>(seed % 3);
    w.check(gradcheck1("max(permuted)", [dim](const std::vector<Tensor>& in) {
      return max(permute(in[0], {1, 2, 0}), dim, false);
    }, {distinct_leaf({3, 4, 2}, seed)}, seed));
  }
}

// Ties: the gradient goes to the first maximal element only (torch), and
// argmax names the same element.
TEST(ReduceTies, max_gradient_goes_to_first_maximal_element) {
  Tensor x = Tensor::from_vector({1, 3, 3, 0, 2, 2, 2, -1}, {2, 4}, DType::f64).requires_grad_();
  Tensor y = max(x, 1);
  EXPECT_EQ(y.to_vector(), (std::vector<double>{3, 2}));
  y.backward(Tensor::from_vector({10, 20}, {2}, DType::f64));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<double>{0, 10, 0, 0, 20, 0, 0, 0}));
  Tensor i = argmax(x.detach(), 1);
  EXPECT_EQ(i.dtype(), DType::i64);
  EXPECT_EQ(i.to_vector(), (std::vector<double>{1, 0}));
  EXPECT_EQ(argmax(x.detach(), 0, true).shape(), (Shape{1, 4}));
  EXPECT_EQ(argmax(x.detach(), 0, true).to_vector(), (std::vector<double>{1, 0, 0, 0}));
  // Ties along a strided dim (dim 0: the vectorised inner-tile path).
  Tensor z = Tensor::from_vector({5, 1, 5, 5, 3, 5}, {3, 2}, DType::f64).requires_grad_();
  EXPECT_EQ(argmax(z.detach(), 0).to_vector(), (std::vector<double>{0, 1}));
  max(z, 0).backward(Tensor::from_vector({1, 2}, {2}, DType::f64));
  EXPECT_EQ(z.grad().to_vector(), (std::vector<double>{1, 0, 0, 2, 0, 0}));
}

TEST(ReduceShapes, keepdim_and_full_reductions) {
  Tensor x = Tensor::ones({2, 3, 4}, DType::f64);
  EXPECT_EQ(sum(x).shape(), Shape{});
  EXPECT_EQ(sum(x).item(), 24.0);
  EXPECT_EQ(sum(x, {}, true).shape(), (Shape{1, 1, 1}));
  EXPECT_EQ(mean(x, {0, 2}).shape(), (Shape{3}));
  EXPECT_EQ(mean(x, {0, 2}, true).shape(), (Shape{1, 3, 1}));
  EXPECT_EQ(max(x, -1).shape(), (Shape{2, 3}));
  EXPECT_EQ(max(x, 1, true).shape(), (Shape{2, 1, 4}));
  // An empty reduced dim: sum 0, mean NaN (as torch).
  EXPECT_EQ(sum(Tensor::zeros({2, 0}), {1}).to_vector(), (std::vector<double>{0, 0}));
  EXPECT_TRUE(std::isnan(mean(Tensor::zeros({0}, DType::f64)).item()));
}

TEST(ShapeErrors, reduce_bad_dim_names_op_and_shape) {
  Tensor x = Tensor::zeros({2, 3});
  auto expect_msg = [](auto&& fn, const char* msg) {
    try {
      fn();
      ADD_FAILURE() << "no exception, expected: " << msg;
    } catch (const std::invalid_argument& e) {
      EXPECT_STREQ(e.what(), msg);
    }
  };
  expect_msg([&] { sum(x, {2}); }, "sum: dim 2 out of range for shape [2, 3]");
  expect_msg([&] { mean(x, {0, -3}); }, "mean: dim -3 out of range for shape [2, 3]");
  expect_msg([&] { sum(x, {1, -1}); }, "sum: dim -1 appears more than once in [1, -1] for shape [2, 3]");
  expect_msg([&] { max(x, 5); }, "max: dim 5 out of range for shape [2, 3]");
  expect_msg([&] { argmax(x, -3); }, "argmax: dim -3 out of range for shape [2, 3]");
  expect_msg([&] { max(Tensor::zeros({2, 0}), 1); }, "max: cannot reduce over dim 1 of size 0 in shape [2, 0]");
}

}  // namespace
}  // namespace auxft
