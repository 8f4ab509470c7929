// conv2d's weight gradient (im2col + GEMM, core/ops/conv2d.cpp) is bitwise the
// same at 1, 2 and 3 threads, on odd shapes chosen so that the thread count
// changes what conv2d_backward_weight splits:
// - the channel blocks (1 vs 2 vs 3 blocks of a 16- or 37-channel input; 4 vs 8
//   blocks of a 128-channel one), which used to move the pixel tiles;
// - the output-channel split of a 1-channel input, whose small blocks used to
//   fall to the Eigen kernel (M <= 16, K <= 32) while one thread ran ours;
// - a 1x1 conv (the image is the column matrix) and a stride-2 5x5.
// Each case also checks dW against a float64 reference, so "equal" cannot
// mean "equally wrong".
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "core/kernels/parallel.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "core/tensor.h"

namespace auxft {
namespace {

struct Case {
  int64_t N, C, OC, H, W, K, S, P;
};

int64_t out_size(int64_t in, const Case& c) { return (in + 2 * c.P - c.K) / c.S + 1; }

std::vector<float> weight_grad(const Case& c, const Tensor& x, const Tensor& w, const Tensor& dy, int threads) {
  set_num_threads(threads);
  Tensor wg = w.detach();
  wg.requires_grad_(true);
  Conv2dParams p;
  p.stride = {c.S, c.S};
  p.padding = {c.P, c.P};
  conv2d(x, wg, Tensor(), p).backward(dy);
  std::vector<float> out;
  for (double v : wg.grad().to_vector()) out.push_back(static_cast<float>(v));
  return out;
}

// dW[o,c,kh,kw] = sum_{n,oh,ow} dy[n,o,oh,ow] * x[n,c,oh*S-P+kh,ow*S-P+kw], in double.
std::vector<double> weight_grad_reference(const Case& c, const std::vector<double>& x, const std::vector<double>& dy) {
  const int64_t OH = out_size(c.H, c), OW = out_size(c.W, c);
  std::vector<double> dw(static_cast<size_t>(c.OC * c.C * c.K * c.K), 0.0);
  for (int64_t n = 0; n < c.N; ++n)
    for (int64_t o = 0; o < c.OC; ++o)
      for (int64_t ci = 0; ci < c.C; ++ci)
        for (int64_t kh = 0; kh < c.K; ++kh)
          for (int64_t kw = 0; kw < c.K; ++kw) {
            double acc = 0;
            for (int64_t oh = 0; oh < OH; ++oh)
              for (int64_t ow = 0; ow < OW; ++ow) {
                const int64_t ih = oh * c.S - c.P + kh, iw = ow * c.S - c.P + kw;
                if (ih < 0 || ih >= c.H || iw < 0 || iw >= c.W) continue;
                acc += dy[static_cast<size_t>(((n * c.OC + o) * OH + oh) * OW + ow)] *
                       x[static_cast<size_t>(((n * c.C + ci) * c.H + ih) * c.W + iw)];
              }
            dw[static_cast<size_t>(((o * c.C + ci) * c.K + kh) * c.K + kw)] += acc;
          }
  return dw;
}

TEST(Conv2dWeightGrad, bitwise_at_one_two_and_three_threads_odd_shapes) {
  const int before = num_threads();
  const Case cases[] = {
      {3, 16, 24, 41, 43, 3, 1, 1},  // 1 vs 2 vs 3 channel blocks, 1763 pixels: several tiles
      {2, 37, 9, 29, 31, 3, 1, 1},   // 37 channels, 9 output channels
      {1, 128, 20, 13, 15, 3, 1, 1}, // 4 vs 8 channel blocks
      {6, 1, 32, 5, 5, 3, 1, 1},     // 1 channel: output-channel blocks of 16 over 25 pixels
      {4, 1, 40, 23, 19, 3, 2, 1},   // 1 channel, stride 2
      {3, 21, 11, 17, 19, 5, 2, 2},  // 5x5 stride 2
      {2, 33, 45, 27, 25, 1, 1, 0},  // 1x1: the image is its own column matrix
  };
  for (const Case& c : cases) {
    Generator gen(c.C * 31 + c.OC * 7 + c.H);
    Tensor x = Tensor::randn({c.N, c.C, c.H, c.W}, gen), w = Tensor::randn({c.OC, c.C, c.K, c.K}, gen);
    Tensor dy = Tensor::randn({c.N, c.OC, out_size(c.H, c), out_size(c.W, c)}, gen);
    const std::vector<float> one = weight_grad(c, x, w, dy, 1);
    const std::vector<float> two = weight_grad(c, x, w, dy, 2);
    const std::vector<float> three = weight_grad(c, x, w, dy, 3);
    const std::string what = "N" + std::to_string(c.N) + " C" + std::to_string(c.C) + " OC" + std::to_string(c.OC) +
                             " " + std::to_string(c.H) + "x" + std::to_string(c.W) + " k" + std::to_string(c.K) +
                             " s" + std::to_string(c.S);
    EXPECT_EQ(one, two) << what;
    EXPECT_EQ(one, three) << what;
    const std::vector<double> ref = weight_grad_reference(c, x.to_vector(), dy.to_vector());
    double err = 0, scale = 1e-30;
    for (size_t i = 0; i < ref.size(); ++i) {
      err = std::max(err, std::abs(one[i] - ref[i]));
      scale = std::max(scale, std::abs(ref[i]));
    }
    EXPECT_LE(err / scale, 1e-5) << what;
  }
  set_num_threads(before);
}

}  // namespace
}  // namespace auxft
