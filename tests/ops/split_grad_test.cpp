// Gradient checks: split and chunk with the multi-output gradcheck, every
// dim, uneven chunks, outputs left unused (their dout is undefined = zero),
// a chunk with two consumers (C2f's last chunk), and a non-contiguous input.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck;
using testing::GradcheckResult;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("split");

using WorstError = testing::WorstErrors;

TEST(Gradcheck, split) {
  WorstError worst{"split"};
  const std::vector<int64_t> dims = {0, 1, 2, -1};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const int64_t dim = dims[seed % dims.size()];
    Shape s = {3, 4, 5};
    const int64_t S = s[dim < 0 ? dim + 3 : dim];
    // Uneven pieces that sum to S, e.g. {1, 2} or {2, 2, 1}.
    std::vector<int64_t> sizes = seed % 2 ? std::vector<int64_t>{1, S - 1}
                                          : std::vector<int64_t>{S / 2, S - S / 2 - 1, 1};
    Tensor x = rand_leaf(s, seed);
    worst.add(gradcheck("split", [&](const std::vector<Tensor>& v) { return split(v[0], sizes, dim); },
                        {x}, seed));
  }
}

TEST(Gradcheck, split_chunk) {
  WorstError worst{"split_chunk"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const int64_t n = 2 + seed % 3;  // 2, 3, 4 chunks of a size-5 dim: 3+2, 2+2+1, 2+2+1
    Tensor x = rand_leaf({2, 5, 3}, seed);
    worst.add(gradcheck("chunk", [&](const std::vector<Tensor>& v) {
      std::vector<Tensor> out = chunk(v[0], n, 1);
      EXPECT_EQ(out[0].shape()[1], (5 + n - 1) / n);
      return out;
    }, {x}, seed));
  }
}

// Only the first and last piece reach the output: the middle one's dout is
// undefined and must count as zero.
TEST(Gradcheck, split_some_outputs_unused) {
  WorstError worst{"split_some_outputs_unused"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = rand_leaf({2, 6, 2}, seed);
    worst.add(gradcheck("split(unused middle)", [](const std::vector<Tensor>& v) {
      std::vector<Tensor> y = chunk(v[0], 3, 1);
      return std::vector<Tensor>{y[0], y[2]};
    }, {x}, seed));
  }
}

// C2f: y = chunk(cv1(x), 2, dim 1); the last chunk feeds the next block and
// the final concat, so its gradient is the sum of two contributions.
TEST(Gradcheck, split_c2f_pattern) {
  WorstError worst{"split_c2f_pattern"};
  for (uint64_t seed : {1, 2, 3}) {
    Tensor x = rand_leaf({2, 4, 3, 3}, seed), w = rand_leaf({1, 2, 3, 3}, seed + 9);
    worst.add(gradcheck("c2f split/concat", [](const std::vector<Tensor>& v) {
      std::vector<Tensor> y = chunk(v[0], 2, 1);
      Tensor m = mul(y[1], v[1]);  // stands in for the Bottleneck
      return std::vector<Tensor>{concat({y[0], y[1], m}, 1)};
    }, {x, w}, seed));
  }
}

TEST(Gradcheck, split_noncontiguous) {
  WorstError worst{"split_noncontiguous"};
  for (uint64_t seed : {1, 2}) {
    Tensor x = rand_leaf({5, 2, 3}, seed);
    worst.add(gradcheck("split(permuted)", [](const std::vector<Tensor>& v) {
      return split(permute(v[0], {1, 0, 2}), {2, 3}, 1);
    }, {x}, seed));
  }
}

TEST(Split, outputs_are_contiguous_copies) {
  Tensor x = Tensor::from_vector({0, 1, 2, 3, 4, 5, 6, 7}, {2, 4});
  std::vector<Tensor> y = split(x, {1, 3}, 1);
  ASSERT_EQ(y.size(), 2u);
  EXPECT_EQ(y[0].to_vector(), (std::vector<double>{0, 4}));
  EXPECT_EQ(y[1].to_vector(), (std::vector<double>{1, 2, 3, 5, 6, 7}));
  EXPECT_TRUE(y[1].is_contiguous());
  EXPECT_NE(y[1].impl().storage, x.impl().storage);
  // torch.chunk semantics: ceil-sized pieces, possibly fewer than asked; i64 works.
  EXPECT_EQ(chunk(Tensor::zeros({2, 6}), 4, 1).size(), 3u);
  EXPECT_EQ(chunk(Tensor::zeros({2, 0}), 3, 1).size(), 3u);
  std::vector<Tensor> z = split(Tensor::from_indices({1, 2, 3}, {3}), {2, 1}, 0);
  EXPECT_EQ(z[1].dtype(), DType::i64);
  EXPECT_EQ(z[1].to_vector(), (std::vector<double>{3}));
}

TEST(ShapeErrors, split_names_op_and_shapes) {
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
  expect_msg([&] { split(x, {2, 2}, 1); }, "split", {"[2, 2]", "sum to 4", "[2, 5, 3]", "size 5"});
  expect_msg([&] { split(x, {6, -1}, 1); }, "split", {"negative", "[2, 5, 3]"});
  expect_msg([&] { split(x, {5}, 3); }, "split", {"dim 3"});
  expect_msg([&] { chunk(x, 0, 1); }, "chunk", {"chunks", "[2, 5, 3]"});
}

}  // namespace
}  // namespace auxft
