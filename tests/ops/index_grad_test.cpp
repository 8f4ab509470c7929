// Gradient checks: index_select and gather with repeated indices (the
// scatter-add backward must sum every contribution), along first, middle and
// last dims, gather with an index smaller than x outside dim, and
// non-contiguous inputs.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "core/ops/ops.h"
#include "core/random.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;
using testing::GradcheckResult;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("index_select");
AUXFT_GRADCHECK_COVERS("gather");

using WorstError = testing::WorstErrors;

// n random indices in [0, size), with at least one value repeated.
Tensor random_index(const Shape& shape, int64_t size, uint64_t seed) {
  Generator gen(seed);
  std::vector<int64_t> v(static_cast<size_t>(numel_of(shape)));
  for (auto& e : v) e = static_cast<int64_t>(gen.randint(static_cast<uint64_t>(size)));
  if (v.size() >= 2) v.back() = v.front();
  return Tensor::from_indices(v, shape);
}

TEST(Gradcheck, index_select) {
  WorstError worst{"index_select"};
  const std::vector<int64_t> dims = {0, 1, 2, -1};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const int64_t dim = dims[seed % dims.size()];
    const Shape s = {3, 4, 2};
    const int64_t S = s[dim < 0 ? dim + 3 : dim];
    Tensor idx = random_index({static_cast<int64_t>(2 + seed % 4)}, S, seed);
    Tensor x = rand_leaf(s, seed);
    worst.add(gradcheck1("index_select", [&](const std::vector<Tensor>& v) {
      return index_select(v[0], dim, idx);
    }, {x}, seed));
  }
}

TEST(Gradcheck, index_select_repeated) {
  WorstError worst{"index_select_repeated"};
  Tensor x = rand_leaf({4, 3}, 1);
  Tensor idx = Tensor::from_indices({2, 0, 2, 2, 1}, {5});
  worst.add(gradcheck1("index_select(2,0,2,2,1)", [&](const std::vector<Tensor>& v) {
    return index_select(v[0], 0, idx);
  }, {x}, 1));
  // The gradient of row 2 is the sum of three output rows: check with ones.
  x.requires_grad_();
  Tensor y = index_select(x, 0, idx);
  y.backward(Tensor::ones({5, 3}, DType::f64));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<double>{1, 1, 1, 1, 1, 1, 3, 3, 3, 0, 0, 0}));
}

TEST(Gradcheck, gather) {
  WorstError worst{"gather"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const int64_t dim = static_cast<int64_t>(seed % 3);
    const Shape xs = {3, 4, 3};
    // Index as large as x along dim + 1 (more picks than slots: repeats), and
    // smaller than x in another dim.
    Shape is = {2, 4, 3};
    is[dim] = xs[dim] + 1;
    if (dim == 0) is[1] = 3;
    Tensor idx = random_index(is, xs[dim], seed);
    Tensor x = rand_leaf(xs, seed);
    worst.add(gradcheck1("gather", [&](const std::vector<Tensor>& v) { return gather(v[0], dim, idx); },
                         {x}, seed));
  }
}

TEST(Gradcheck, gather_noncontiguous) {
  WorstError worst{"gather_noncontiguous"};
  for (uint64_t seed : {1, 2}) {
    Tensor x = rand_leaf({4, 3}, seed);  // used as its (3, 4) transpose
    Tensor idx = random_index({3, 5}, 4, seed);
    worst.add(gradcheck1("gather(transposed, dim -1)", [&](const std::vector<Tensor>& v) {
      return gather(transpose(v[0], 0, 1), -1, idx);
    }, {x}, seed));
    Tensor sel = random_index({6}, 3, seed + 5);
    worst.add(gradcheck1("index_select(transposed)", [&](const std::vector<Tensor>& v) {
      return index_select(transpose(v[0], 0, 1), 0, sel);
    }, {x}, seed));
  }
}

TEST(Index, int64_values_and_torch_semantics) {
  // torch.gather(x, 1, [[0, 0], [1, 0]]) on [[1, 2], [3, 4]] = [[1, 1], [4, 3]].
  Tensor x = Tensor::from_vector({1, 2, 3, 4}, {2, 2});
  EXPECT_EQ(gather(x, 1, Tensor::from_indices({0, 0, 1, 0}, {2, 2})).to_vector(),
            (std::vector<double>{1, 1, 4, 3}));
  Tensor labels = Tensor::from_indices({10, 11, 12}, {3});
  Tensor picked = index_select(labels, 0, Tensor::from_indices({2, 2, 0}, {3}));
  EXPECT_EQ(picked.dtype(), DType::i64);
  EXPECT_EQ(picked.to_vector(), (std::vector<double>{12, 12, 10}));
}

TEST(ShapeErrors, index_names_op_value_and_shape) {
  auto expect_msg = [](auto&& fn, const char* op, const std::vector<std::string>& parts) {
    try {
      fn();
      ADD_FAILURE() << "no exception";
    } catch (const std::invalid_argument& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind(std::string(op) + ": ", 0), 0u) << m;
      for (const auto& p : parts) EXPECT_NE(m.find(p), std::string::npos) << m << " lacks " << p;
    }
  };
  const Tensor x = Tensor::zeros({2, 5, 3});
  expect_msg([&] { index_select(x, 1, Tensor::from_indices({0, 7}, {2})); }, "index_select",
             {"index 7", "dim 1", "size 5", "[2, 5, 3]"});
  expect_msg([&] { index_select(x, 1, Tensor::from_indices({-1}, {1})); }, "index_select", {"index -1"});
  expect_msg([&] { index_select(x, 1, Tensor::from_indices({0, 1}, {1, 2})); }, "index_select", {"1-D", "[1, 2]"});
  expect_msg([&] { index_select(x, 1, Tensor::zeros({2})); }, "index_select", {"int64", "float32"});
  expect_msg([&] { gather(x, 2, Tensor::from_indices({0, 3}, {1, 1, 2})); }, "gather",
             {"index 3", "dim 2", "size 3", "[2, 5, 3]"});
  expect_msg([&] { gather(x, 0, Tensor::from_indices({0, 0}, {1, 2})); }, "gather", {"rank", "[1, 2]", "[2, 5, 3]"});
  expect_msg([&] { gather(x, 0, Tensor::from_indices(std::vector<int64_t>(6, 0), {1, 6, 1})); }, "gather",
             {"[1, 6, 1]", "[2, 5, 3]"});
}

}  // namespace
}  // namespace auxft
