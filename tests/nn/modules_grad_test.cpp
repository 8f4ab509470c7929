// Gradient checks of the YOLOv8 modules (STYLE.md 3.3): Conv, Bottleneck,
// C2f, SPPF and Detect on tiny channel counts, in float64, train and eval
// mode, with respect to the input AND every trainable parameter. None of them
// has a hand-written backward; this proves the composition through the tape
// (shortcut and split/concat accumulation included). The sizes put every case
// in the harness's fast mode (random v^T J u probes), which keeps the suite
// to a few seconds.
#include <gtest/gtest.h>

#include <cstdio>
#include <functional>

#include "core/autograd/grad_mode.h"
#include "core/random.h"
#include "nn/conv.h"
#include "nn/yolo/c2f.h"
#include "nn/yolo/detect.h"
#include "nn/yolo/postprocess.h"
#include "nn/yolo/sppf.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft::nn {
namespace {
using testing::GradcheckResult;
using testing::rand_leaf;

const std::vector<uint64_t> kSeeds = {1, 2};

// Random BN affine parameters and (for eval) running statistics, so that BN
// is not the identity; the module is moved to float64 first.
void randomize_bn(Module& m, uint64_t seed) {
  m.to(DType::f64);
  Generator gen(seed * 31 + 5);
  NoGradGuard g;
  for (auto& [n, t] : m.named_buffers()) {
    if (n.size() >= 12 && n.compare(n.size() - 12, 12, "running_mean") == 0)
      t.copy_(Tensor::rand(t.shape(), gen, -0.3, 0.3, DType::f64));
    if (n.size() >= 11 && n.compare(n.size() - 11, 11, "running_var") == 0)
      t.copy_(Tensor::rand(t.shape(), gen, 0.5, 1.5, DType::f64));
  }
}

// Leaves: the input, then every trainable parameter (BN gamma in [0.5, 1.5],
// beta in [-0.5, 0.5], conv tensors as initialised).
std::vector<Tensor> leaves_for(const Module& m, const Tensor& x, uint64_t seed) {
  std::vector<Tensor> leaves{x};
  uint64_t k = 0;
  for (const auto& [n, p] : m.named_parameters(true)) {
    ++k;
    const bool bn = n.find("bn.") != std::string::npos;
    if (bn && n.compare(n.size() - 6, 6, "weight") == 0)
      leaves.push_back(rand_leaf(p.shape(), seed * 1000 + k, 0.5, 1.5));
    else if (bn)
      leaves.push_back(rand_leaf(p.shape(), seed * 1000 + k, -0.5, 0.5));
    else
      leaves.push_back(p.detach().to(DType::f64).requires_grad_(true));
  }
  return leaves;
}

using MultiFn = std::function<std::vector<Tensor>(const std::vector<Tensor>&)>;

// Gradcheck of fwd(inputs) where inputs[0..n_inputs) are data and the rest
// are bound as the module's trainable parameters.
void check_module(const std::string& label, Module& m, const std::vector<Tensor>& data, uint64_t seed, bool train,
                  const std::function<std::vector<Tensor>(const std::vector<Tensor>&)>& fwd) {
  randomize_bn(m, seed);
  m.train(train);
  std::vector<Tensor> leaves = data;
  const std::vector<Tensor> params = leaves_for(m, data[0], seed);
  leaves.insert(leaves.end(), params.begin() + 1, params.end());
  const size_t nd = data.size();
  MultiFn f = [&](const std::vector<Tensor>& in) {
    m.bind_parameters(std::vector<Tensor>(in.begin() + static_cast<std::ptrdiff_t>(nd), in.end()));
    return fwd(std::vector<Tensor>(in.begin(), in.begin() + static_cast<std::ptrdiff_t>(nd)));
  };
  const std::string full = label + (train ? " [train]" : " [eval]");
  GradcheckResult r = testing::gradcheck(full, f, leaves, seed);
  std::printf("%s", r.report.c_str());
  EXPECT_TRUE(r.ok) << r.report;
  EXPECT_TRUE(r.fast_mode) << full << ": expected fast mode for a module check";
}

template <typename M>
void check_unary(const std::string& label, const std::function<std::shared_ptr<M>(Generator*)>& make,
                 const Shape& x_shape, bool train) {
  for (uint64_t seed : kSeeds) {
    Generator gen(seed);
    auto m = make(&gen);
    check_module(label, *m, {rand_leaf(x_shape, seed + 77)}, seed, train,
                 [&](const std::vector<Tensor>& in) { return std::vector<Tensor>{m->forward(in[0])}; });
  }
}

TEST(ModuleGradcheck, Conv) {
  // k3 s2 (the downsampling convs) and k1 s1 (C2f / SPPF projections), odd sizes.
  for (bool train : {true, false}) {
    check_unary<Conv>("Conv(3->4, k3 s2)", [](Generator* g) { return std::make_shared<Conv>(3, 4, 3, 2, g); },
                      {2, 3, 7, 5}, train);
    check_unary<Conv>("Conv(4->5, k1 s1)", [](Generator* g) { return std::make_shared<Conv>(4, 5, 1, 1, g); },
                      {1, 4, 5, 6}, train);
  }
}

TEST(ModuleGradcheck, Bottleneck) {
  for (bool train : {true, false}) {
    check_unary<Bottleneck>("Bottleneck(4->4, shortcut)",
                            [](Generator* g) { return std::make_shared<Bottleneck>(4, 4, true, std::array<int64_t, 2>{3, 3}, 1.0, g); },
                            {1, 4, 5, 5}, train);
    check_unary<Bottleneck>("Bottleneck(3->4, no shortcut)",
                            [](Generator* g) { return std::make_shared<Bottleneck>(3, 4, true, std::array<int64_t, 2>{3, 3}, 0.5, g); },
                            {2, 3, 4, 3}, train);
  }
}

TEST(ModuleGradcheck, C2f) {
  for (bool train : {true, false}) {
    check_unary<C2f>("C2f(4->6, n=2, shortcut)", [](Generator* g) { return std::make_shared<C2f>(4, 6, 2, true, 0.5, g); },
                     {1, 4, 6, 5}, train);
    check_unary<C2f>("C2f(6->4, n=1)", [](Generator* g) { return std::make_shared<C2f>(6, 4, 1, false, 0.5, g); },
                     {2, 6, 3, 4}, train);
  }
}

TEST(ModuleGradcheck, SPPF) {
  // The pools' k5 s1 p2 windows see every value of these small maps.
  for (bool train : {true, false})
    check_unary<SPPF>("SPPF(4->3, k5)", [](Generator* g) { return std::make_shared<SPPF>(4, 3, 5, g); }, {1, 4, 6, 7},
                      train);
}

TEST(ModuleGradcheck, Detect) {
  // Three levels at strides 8/16/32 of a 64x48 input; batch 2 so that the
  // smallest level still has 8 values per BN channel.
  for (uint64_t seed : kSeeds) {
    Generator gen(seed);
    Detect d(3, {4, 6, 8}, &gen);
    const std::vector<Tensor> xs = {rand_leaf({2, 4, 8, 6}, seed + 1), rand_leaf({2, 6, 4, 3}, seed + 2),
                                    rand_leaf({2, 8, 2, 2}, seed + 3)};
    // Training mode: the three raw maps [B, 64 + nc, H, W].
    check_module("Detect(nc=3) maps", d, xs, seed, true, [&](const std::vector<Tensor>& in) { return d.forward(in).maps; });
    // Eval mode: the decoded [B, 4 + nc, A] (DFL softmax, dist2bbox, sigmoid).
    check_module("Detect(nc=3) decoded", d, xs, seed, false,
                 [&](const std::vector<Tensor>& in) { return std::vector<Tensor>{d.forward(in).y}; });
  }
}

TEST(DetectForward, graph_decode_matches_reference_loops) {
  // Detect's tape-based decode vs decode_raw_maps (plain loops), float64.
  Generator gen(4);
  Detect d(5, {4, 6, 8}, &gen);
  d.to(DType::f64);
  d.eval();
  Generator g2(9);
  const std::vector<Tensor> xs = {Tensor::randn({2, 4, 8, 6}, g2, DType::f64), Tensor::randn({2, 6, 4, 3}, g2, DType::f64),
                                  Tensor::randn({2, 8, 2, 2}, g2, DType::f64)};
  NoGradGuard ng;
  Detect::Output out = d.forward(xs);
  ASSERT_EQ(out.y.shape(), (Shape{2, 9, 48 + 12 + 4}));
  const Tensor ref = decode_raw_maps(out.maps, 5, d.stride);
  const std::vector<double> a = out.y.to_vector(), b = ref.to_vector();
  double worst = 0;
  for (size_t i = 0; i < a.size(); ++i) worst = std::max(worst, std::abs(a[i] - b[i]) / std::max(1.0, std::abs(b[i])));
  EXPECT_LT(worst, 1e-12);
  // Train mode returns the maps only; eval adds y.
  d.train();
  EXPECT_FALSE(d.forward(xs).y.defined());
}

}  // namespace
}  // namespace auxft::nn
