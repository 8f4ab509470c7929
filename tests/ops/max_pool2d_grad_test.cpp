// Gradient checks: max_pool2d (SPPF's k5 s1 p2, k3 s2 p1, k2 s2, asymmetric,
// non-contiguous). Inputs are distinct values >= 0.01 apart (distinct_leaf),
// so no window holds a tie and the max is differentiable. The tie rule
// itself (first max gets the gradient) is checked against torch in
// conv2d_forward_test.cpp and by hand below.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::distinct_leaf;
using testing::gradcheck1;
using testing::GradcheckOptions;
using testing::GradcheckResult;
using testing::rand_int;

AUXFT_GRADCHECK_COVERS("max_pool2d");

GradcheckOptions full_opts() { return testing::full_jacobian_options(40000); }

using ErrLog = testing::WorstErrors;

Pool2dParams pool(int64_t kh, int64_t kw, int64_t sh, int64_t sw, int64_t ph, int64_t pw) {
  Pool2dParams p;
  p.kernel = {kh, kw};
  p.stride = {sh, sw};
  p.padding = {ph, pw};
  return p;
}

// distinct_leaf values span +-0.005 * numel; for big inputs they are scaled
// down (spacing stays >= 5e-4, far above the finite-difference steps) so
// that fast mode's absolute step (sqrt(eps) on t, Ceres' floor) is not
// swamped by the rounding of x + t u at |x| ~ 100.
void check_pool(ErrLog& log, const Shape& shape, const Pool2dParams& p, uint64_t seed,
                const GradcheckOptions& opt = full_opts()) {
  Tensor x = distinct_leaf(shape, seed);
  if (x.numel() > 1000) x = mul_scalar(x, 0.05);
  log.add(gradcheck1("max_pool2d " + shape_str(shape), [p](const std::vector<Tensor>& v) { return max_pool2d(v[0], p); },
                     {x}, seed, opt));
}

// Random N in [1,2], C in [1,3], H, W in [lo, 8].
Shape random_shape(uint64_t seed, int64_t lo) {
  uint64_t s = seed * 101;
  const int64_t N = rand_int(s, 1, 2), C = rand_int(s, 1, 3);
  return {N, C, rand_int(s, lo, 8), rand_int(s, lo, 8)};
}

TEST(Gradcheck, max_pool2d_k5s1p2) {
  ErrLog log{"max_pool2d_k5s1p2"};
  for (uint64_t seed : testing::gradcheck_seeds()) check_pool(log, random_shape(seed, 1), pool(5, 5, 1, 1, 2, 2), seed);
}

// SPPF: three k5 s1 p2 pools in a row (each pool's input is the last output).
TEST(Gradcheck, max_pool2d_sppf_chain) {
  ErrLog log{"max_pool2d_sppf_chain"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = distinct_leaf({1, 2, 6, 5}, seed);
    const Pool2dParams p = pool(5, 5, 1, 1, 2, 2);
    log.add(gradcheck1("sppf chain", [p](const std::vector<Tensor>& v) {
      Tensor y1 = max_pool2d(v[0], p), y2 = max_pool2d(y1, p), y3 = max_pool2d(y2, p);
      return concat({v[0], y1, y2, y3}, 1);
    }, {x}, seed, full_opts()));
  }
}

TEST(Gradcheck, max_pool2d_k3s2p1) {
  ErrLog log{"max_pool2d_k3s2p1"};
  for (uint64_t seed : testing::gradcheck_seeds()) check_pool(log, random_shape(seed, 1), pool(3, 3, 2, 2, 1, 1), seed);
}

TEST(Gradcheck, max_pool2d_k2s2) {
  ErrLog log{"max_pool2d_k2s2"};
  for (uint64_t seed : testing::gradcheck_seeds()) check_pool(log, random_shape(seed, 2), pool(2, 2, 2, 2, 0, 0), seed);
}

TEST(Gradcheck, max_pool2d_asymmetric) {
  ErrLog log{"max_pool2d_asymmetric"};
  // Two stride-1 cases (the flat SPPF path) and two strided (the row path).
  const Pool2dParams ps[] = {pool(3, 2, 1, 1, 1, 1), pool(2, 4, 2, 1, 1, 2), pool(1, 3, 1, 1, 0, 1), pool(4, 1, 3, 1, 2, 0)};
  for (uint64_t seed : testing::gradcheck_seeds()) check_pool(log, random_shape(seed, 4), ps[seed % 4], seed);
}

TEST(Gradcheck, max_pool2d_noncontiguous_input) {
  ErrLog log{"max_pool2d_noncontiguous_input"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = distinct_leaf({2, 5, 6, 3}, seed);  // N, H, W, C
    const Pool2dParams p = seed % 2 ? pool(5, 5, 1, 1, 2, 2) : pool(3, 3, 2, 2, 1, 1);
    log.add(gradcheck1("max_pool2d permuted", [p](const std::vector<Tensor>& v) {
      return max_pool2d(permute(v[0], {0, 3, 1, 2}), p);
    }, {x}, seed, full_opts()));
  }
}

// Many planes (parallel over planes) and wide rows (vectorised interior).
TEST(Gradcheck, max_pool2d_large) {
  ErrLog log{"max_pool2d_large"};
  GradcheckOptions fast;
  fast.max_full_elements = 0;
  for (uint64_t seed : testing::gradcheck_seeds())
    check_pool(log, {2, 8, 21, 23}, seed % 2 ? pool(5, 5, 1, 1, 2, 2) : pool(3, 3, 2, 2, 1, 1), seed, fast);
}

// Ties: every window of a constant input is all ties; the first tap in
// row-major window order (the top-left in-image one) takes the gradient.
TEST(MaxPool2d, ties_send_gradient_to_first_max) {
  Tensor x = Tensor::zeros({1, 1, 3, 3}, DType::f64).requires_grad_();
  Tensor y = max_pool2d(x, pool(2, 2, 1, 1, 0, 0));  // 2x2 windows at (0,0),(0,1),(1,0),(1,1)
  y.backward(Tensor::ones({1, 1, 2, 2}, DType::f64));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<double>{1, 1, 0, 1, 1, 0, 0, 0, 0}));
  // With padding, the first in-image tap: window (0,0) of k3 p1 starts at (-1,-1).
  Tensor x2 = Tensor::zeros({1, 1, 2, 2}, DType::f64).requires_grad_();
  max_pool2d(x2, pool(3, 3, 1, 1, 1, 1)).backward(Tensor::ones({1, 1, 2, 2}, DType::f64));
  EXPECT_EQ(x2.grad().to_vector(), (std::vector<double>{4, 0, 0, 0}));
}

TEST(ShapeErrors, max_pool2d_names_op_and_shapes) {
  auto msg = [](const Tensor& x, const Pool2dParams& p) {
    try {
      max_pool2d(x, p);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_EQ(msg(Tensor::zeros({1, 1, 8, 8}), pool(3, 3, 1, 1, 2, 2)),
            "max_pool2d: padding must be at most half the kernel; got input [1, 1, 8, 8], kernel [3, 3], "
            "stride [1, 1], padding [2, 2]");
  EXPECT_NE(msg(Tensor::zeros({8, 8}), pool(2, 2, 2, 2, 0, 0)).find("max_pool2d: expected input (N,C,H,W); got input [8, 8]"),
            std::string::npos);
  EXPECT_NE(msg(Tensor::zeros({1, 1, 2, 2}), pool(5, 5, 1, 1, 1, 1)).find("max_pool2d: kernel larger"), std::string::npos);
  EXPECT_NE(msg(Tensor::zeros({1, 1, 4, 4}), pool(2, 2, 0, 1, 0, 0)).find("[1, 1, 4, 4]"), std::string::npos);
}

}  // namespace
}  // namespace auxft
