// Gradient checks: matmul with plain, batched and broadcast batch dims
// (attention's [B,H,T,D] x [B,H,D,T], a linear layer's [B,T,K] x [K,N]),
// non-contiguous operands, and shapes that take the threaded paths.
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

AUXFT_GRADCHECK_COVERS("matmul");

GradcheckOptions full_opts() { return testing::full_jacobian_options(40000); }

using ErrLog = testing::WorstErrors;

void check_pair(ErrLog& log, const Shape& sa, const Shape& sb, uint64_t seed, const GradcheckOptions& opt = full_opts()) {
  Tensor a = rand_leaf(sa, seed), b = rand_leaf(sb, seed + 1000);
  log.add(gradcheck1("matmul " + shape_str(sa) + " x " + shape_str(sb),
                     [](const std::vector<Tensor>& v) { return matmul(v[0], v[1]); }, {a, b}, seed, opt));
}

TEST(Gradcheck, matmul_2d) {
  ErrLog log{"matmul_2d"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    uint64_t s = seed * 31;
    const int64_t M = rand_int(s, 1, 7), K = rand_int(s, 1, 7), N = rand_int(s, 1, 7);
    check_pair(log, {M, K}, {K, N}, seed);
  }
}

// [B,H,T,D] x [B,H,D,T]: attention scores.
TEST(Gradcheck, matmul_batched_4d) {
  ErrLog log{"matmul_batched_4d"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    uint64_t s = seed * 17;
    const int64_t B = rand_int(s, 1, 2), H = rand_int(s, 1, 3), T = rand_int(s, 1, 5), D = rand_int(s, 1, 4);
    check_pair(log, {B, H, T, D}, {B, H, D, T}, seed);
  }
}

// [B,T,K] x [K,N]: b broadcast over the batch (folded into one GEMM).
TEST(Gradcheck, matmul_broadcast_rhs) {
  ErrLog log{"matmul_broadcast_rhs"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    uint64_t s = seed * 13;
    const int64_t B = rand_int(s, 1, 3), T = rand_int(s, 1, 5), K = rand_int(s, 1, 5), N = rand_int(s, 1, 5);
    check_pair(log, {B, T, K}, {K, N}, seed);
  }
}

// a broadcast: [M,K] x [B,K,N]; both broadcast: [2,1,M,K] x [1,3,K,N];
// size-1 batch dims against larger ones: [1,M,K] x [3,K,N].
TEST(Gradcheck, matmul_broadcast_both) {
  ErrLog log{"matmul_broadcast_both"};
  const std::pair<Shape, Shape> pairs[] = {
      {{3, 4}, {2, 4, 5}}, {{2, 1, 3, 2}, {1, 3, 2, 4}}, {{1, 2, 3}, {3, 3, 2}}, {{2, 3, 1, 4}, {3, 4, 2}}};
  for (uint64_t seed : testing::gradcheck_seeds()) check_pair(log, pairs[seed % 4].first, pairs[seed % 4].second, seed);
}

TEST(Gradcheck, matmul_noncontiguous) {
  ErrLog log{"matmul_noncontiguous"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor a = rand_leaf({2, 5, 3}, seed), b = rand_leaf({4, 5}, seed + 1000);  // a^T per batch, b^T
    log.add(gradcheck1("matmul transposed", [](const std::vector<Tensor>& v) {
      return matmul(transpose(v[0], 1, 2), transpose(v[1], 0, 1));
    }, {a, b}, seed, full_opts()));
  }
}

// Fast mode: big enough for the GEMM thread split ([4,25,30] x [30,40]
// folds to 100x40x30) and for parallel_for over batch slices.
TEST(Gradcheck, matmul_large) {
  ErrLog log{"matmul_large"};
  GradcheckOptions fast;
  fast.max_full_elements = 0;
  const std::pair<Shape, Shape> pairs[] = {
      {{4, 25, 30}, {30, 40}}, {{16, 16, 16}, {16, 16, 16}}, {{70, 33}, {33, 65}}, {{2, 8, 16, 9}, {2, 1, 9, 20}}};
  for (uint64_t seed : testing::gradcheck_seeds()) check_pair(log, pairs[seed % 4].first, pairs[seed % 4].second, seed, fast);
}

TEST(ShapeErrors, matmul_names_op_and_shapes) {
  auto msg = [](const Tensor& a, const Tensor& b) {
    try {
      matmul(a, b);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_EQ(msg(Tensor::zeros({2, 3}), Tensor::zeros({4, 5})), "matmul: inner dims differ (3 vs 4): [2, 3] x [4, 5]");
  EXPECT_EQ(msg(Tensor::zeros({2, 2, 3}), Tensor::zeros({3, 3, 4})),
            "matmul: batch dims do not broadcast: [2, 2, 3] x [3, 3, 4]");
  EXPECT_EQ(msg(Tensor::zeros({3}), Tensor::zeros({3, 4})), "matmul: operands must be at least 2-D; got [3] x [3, 4]");
  EXPECT_NE(msg(Tensor::zeros({2, 3}), Tensor::zeros({3, 4}, DType::f64)).find("matmul: dtype mismatch"), std::string::npos);
}

}  // namespace
}  // namespace auxft
