// Gradient checks: conv2d (x, weight, bias) over the kernel sizes, strides
// and paddings YOLOv8 / AuXFT / DINOv2 use, odd sizes, channel counts that
// are not multiples of 8, with and without bias, non-contiguous inputs, and
// shapes big enough to take the tiled and multithreaded paths (fast mode).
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

AUXFT_GRADCHECK_COVERS("conv2d");

// Full Jacobians for these small cases cost a few ms each; allow them
// (outputs * inputs) well above the harness default.
GradcheckOptions full_opts() { return testing::full_jacobian_options(60000); }
GradcheckOptions fast_opts() {
  GradcheckOptions o;
  o.max_full_elements = 0;  // always fast mode (v^T J u)
  return o;
}

using ErrLog = testing::WorstErrors;

struct Case {
  Shape x, w;
  Conv2dParams p;
  bool bias;
};

Conv2dParams params(int64_t sh, int64_t sw, int64_t ph, int64_t pw) {
  Conv2dParams p;
  p.stride = {sh, sw};
  p.padding = {ph, pw};
  return p;
}

// Runs gradcheck over x, w (and b) for one case; bias = undefined if !c.bias.
void check_case(ErrLog& log, const std::string& label, const Case& c, uint64_t seed,
                const GradcheckOptions& opt) {
  Tensor x = rand_leaf(c.x, seed), w = rand_leaf(c.w, seed + 1000);
  std::vector<Tensor> leaves{x, w};
  if (c.bias) leaves.push_back(rand_leaf({c.w[0]}, seed + 2000));
  const Conv2dParams p = c.p;
  log.add(gradcheck1(label, [p](const std::vector<Tensor>& v) {
    return conv2d(v[0], v[1], v.size() > 2 ? v[2] : Tensor(), p);
  }, leaves, seed, opt));
}

// Random small shape for kernel kh x kw: N in [1,2], C in [1,5], OC in
// [1,5], H, W in [kh, 7] (odd sizes included), bias on odd seeds.
Case random_case(uint64_t seed, int64_t kh, int64_t kw, Conv2dParams p) {
  uint64_t s = seed * 7919;
  const int64_t N = rand_int(s, 1, 2), C = rand_int(s, 1, 5), OC = rand_int(s, 1, 5);
  const int64_t H = rand_int(s, std::max<int64_t>(1, kh - 2 * p.padding[0]), 7);
  const int64_t W = rand_int(s, std::max<int64_t>(1, kw - 2 * p.padding[1]), 7);
  return {{N, C, H, W}, {OC, C, kh, kw}, p, seed % 2 == 1};
}

TEST(Gradcheck, conv2d_k3s2p1) {
  ErrLog log{"conv2d_k3s2p1"};
  for (uint64_t seed : testing::gradcheck_seeds())
    check_case(log, "conv2d k3s2p1", random_case(seed, 3, 3, params(2, 2, 1, 1)), seed, full_opts());
}

TEST(Gradcheck, conv2d_k3s1p1) {
  ErrLog log{"conv2d_k3s1p1"};
  for (uint64_t seed : testing::gradcheck_seeds())
    check_case(log, "conv2d k3s1p1", random_case(seed, 3, 3, params(1, 1, 1, 1)), seed, full_opts());
}

// 1x1 stride 1 pad 0: the im2col-free path.
TEST(Gradcheck, conv2d_k1s1p0) {
  ErrLog log{"conv2d_k1s1p0"};
  for (uint64_t seed : testing::gradcheck_seeds())
    check_case(log, "conv2d k1s1p0", random_case(seed, 1, 1, params(1, 1, 0, 0)), seed, full_opts());
}

// 1x1 with stride 2 or padding goes through im2col.
TEST(Gradcheck, conv2d_k1_strided_padded) {
  ErrLog log{"conv2d_k1_strided_padded"};
  for (uint64_t seed : testing::gradcheck_seeds())
    check_case(log, "conv2d k1 s2/p1", random_case(seed, 1, 1, params(2, 1 + seed % 2, seed % 2, 1)), seed,
               full_opts());
}

TEST(Gradcheck, conv2d_k5p2) {
  ErrLog log{"conv2d_k5p2"};
  for (uint64_t seed : testing::gradcheck_seeds())
    check_case(log, "conv2d k5p2", random_case(seed, 5, 5, params(1 + seed % 2, 1, 2, 2)), seed, full_opts());
}

// DINOv2's patch embedding: k14 s14 on a 28x28 input (2x2 patches).
TEST(Gradcheck, conv2d_k14s14) {
  ErrLog log{"conv2d_k14s14"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const int64_t C = seed % 2 ? 3 : 2, OC = 3 + seed % 3;
    check_case(log, "conv2d k14s14", {{1, C, 28, 28}, {OC, C, 14, 14}, params(14, 14, 0, 0), seed % 2 == 0},
               seed, fast_opts());
  }
}

// Asymmetric kernel, stride and padding, odd sizes.
TEST(Gradcheck, conv2d_asymmetric) {
  ErrLog log{"conv2d_asymmetric"};
  const Case cases[] = {
      {{2, 3, 7, 5}, {4, 3, 3, 2}, params(2, 1, 1, 0), true},
      {{1, 2, 6, 7}, {3, 2, 2, 3}, params(1, 2, 0, 1), false},
      {{1, 3, 5, 9}, {2, 3, 1, 3}, params(1, 3, 0, 1), true},
      {{2, 1, 9, 4}, {3, 1, 5, 1}, params(3, 1, 2, 0), false},
  };
  for (uint64_t seed : testing::gradcheck_seeds())
    check_case(log, "conv2d asymmetric", cases[seed % 4], seed, full_opts());
}

// Channel counts 3, 5, 7 (not multiples of 8), with and without bias.
TEST(Gradcheck, conv2d_odd_channels) {
  ErrLog log{"conv2d_odd_channels"};
  const int64_t chans[] = {3, 5, 7};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const int64_t C = chans[seed % 3], OC = chans[(seed + 1) % 3];
    check_case(log, "conv2d odd channels", {{1, C, 5, 4}, {OC, C, 3, 3}, params(1, 1, 1, 1), seed % 2 == 0},
               seed, full_opts());
  }
}

// Non-contiguous x and w: permuted views of NHWC / (KH,KW,C,OC) storage.
TEST(Gradcheck, conv2d_noncontiguous_input) {
  ErrLog log{"conv2d_noncontiguous_input"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = rand_leaf({1, 5, 6, 3}, seed);        // N, H, W, C
    Tensor w = rand_leaf({3, 3, 3, 4}, seed + 1000);  // KH, KW, C, OC
    Tensor b = rand_leaf({4}, seed + 2000);
    const Conv2dParams p = params(1 + seed % 2, 1, 1, 1);
    log.add(gradcheck1("conv2d permuted", [p](const std::vector<Tensor>& v) {
      return conv2d(permute(v[0], {0, 3, 1, 2}), permute(v[1], {3, 2, 0, 1}), v[2], p);
    }, {x, w, b}, seed, full_opts()));
  }
}

// Only some inputs need grad (frozen weight; input without grad as in the
// RGB stem): the others' saved tensors are skipped and must not be needed.
TEST(Gradcheck, conv2d_partial_requires_grad) {
  ErrLog log{"conv2d_partial_requires_grad"};
  for (uint64_t seed : testing::gradcheck_seeds()) {
    Tensor x = rand_leaf({1, 3, 6, 5}, seed), w = rand_leaf({4, 3, 3, 3}, seed + 1000);
    const Conv2dParams p = params(2, 2, 1, 1);
    if (seed % 2)
      log.add(gradcheck1("conv2d dx only", [w, p](const std::vector<Tensor>& v) { return conv2d(v[0], w, Tensor(), p); },
                         {x}, seed, full_opts()));
    else
      log.add(gradcheck1("conv2d dW only", [x, p](const std::vector<Tensor>& v) { return conv2d(x, v[0], Tensor(), p); },
                         {w}, seed, full_opts()));
  }
}

// Larger shapes (fast mode): several pixel tiles per image (tile starts in
// the middle of an output row), channel-block splits over threads, the GEMM
// thread split, and the 1x1 path with many channels.
TEST(Gradcheck, conv2d_tiled_large) {
  ErrLog log{"conv2d_tiled_large"};
  const Case cases[] = {
      {{1, 1, 47, 45}, {3, 1, 5, 5}, params(1, 1, 2, 2), true},     // backward tiles (P = 2115 > L = 1952)
      {{2, 7, 27, 23}, {9, 7, 3, 3}, params(1, 1, 1, 1), false},    // forward tiles mid-row
      {{3, 19, 13, 11}, {21, 19, 3, 3}, params(2, 2, 1, 1), true},  // odd channels, s2
      {{2, 40, 12, 13}, {24, 40, 1, 1}, params(1, 1, 0, 0), true},  // 1x1, GEMM split
  };
  for (uint64_t seed : testing::gradcheck_seeds())
    check_case(log, "conv2d tiled", cases[seed % 4], seed, fast_opts());
}

TEST(ShapeErrors, conv2d_names_op_and_shapes) {
  auto expect_msg = [](const std::function<void()>& f, const std::vector<std::string>& parts) {
    try {
      f();
      FAIL() << "no exception";
    } catch (const std::invalid_argument& e) {
      const std::string m = e.what();
      EXPECT_EQ(m.rfind("conv2d: ", 0), 0u) << m;
      for (const auto& part : parts) EXPECT_NE(m.find(part), std::string::npos) << m << " lacks " << part;
    }
  };
  const Tensor x = Tensor::zeros({1, 3, 8, 8}), w = Tensor::zeros({4, 3, 3, 3});
  expect_msg([&] { conv2d(x, Tensor::zeros({4, 2, 3, 3}), Tensor()); }, {"[1, 3, 8, 8]", "[4, 2, 3, 3]"});
  expect_msg([&] { conv2d(Tensor::zeros({3, 8, 8}), w, Tensor()); }, {"[3, 8, 8]", "[4, 3, 3, 3]"});
  expect_msg([&] { conv2d(x, w, Tensor::zeros({5})); }, {"[1, 3, 8, 8]", "bias [5]"});
  expect_msg([&] { conv2d(x, Tensor::zeros({4, 3, 9, 9}), Tensor()); }, {"[1, 3, 8, 8]", "[4, 3, 9, 9]"});
  expect_msg([&] { conv2d(x, w, Tensor(), params(0, 1, 0, 0)); }, {"stride", "[1, 3, 8, 8]"});
  expect_msg([&] { conv2d(x, w.to(DType::f64), Tensor()); }, {"dtype", "float32", "float64"});
}

}  // namespace
}  // namespace auxft
