// The gradient-ready hook of the tape (core/autograd/tape.h, used by the
// data-parallel reducer to start all-reduces during backward): it fires once
// per leaf of the graph, only after the leaf's last consumer has run, so the
// gradient it sees is the final one; leaves outside the graph never fire.
#include <gtest/gtest.h>

#include <map>
#include <vector>

#include "core/autograd/tape.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

struct Firing {
  const TensorImpl* leaf;
  std::vector<double> grad;  // .grad when the hook fired (empty: undefined)
};

std::vector<double> grad_values(const TensorImpl& leaf) {
  return leaf.grad ? Tensor(leaf.grad).to_vector() : std::vector<double>{};
}

// z = sum(a*c + b + (c*c)*c): c has three consumer nodes (one of them uses it
// twice), a and b one each, u none.  dz/da = c, dz/db = 1, dz/dc = a + 3c^2.
TEST(GradReadyHook, FiresOncePerLeafWithItsFinalGradient) {
  Tensor a = Tensor::from_vector({1, -2, 3}, {3}, DType::f64).requires_grad_();
  Tensor b = Tensor::from_vector({4, 5, 6}, {3}, DType::f64).requires_grad_();
  Tensor c = Tensor::from_vector({0.5, 2, -1}, {3}, DType::f64).requires_grad_();
  Tensor u = Tensor::from_vector({7, 8, 9}, {3}, DType::f64).requires_grad_();
  Tensor z = sum(add(add(mul(a, c), b), mul(mul(c, c), c)));

  std::vector<Firing> fired;
  {
    GradReadyHookGuard guard([&](TensorImpl& leaf) { fired.push_back({&leaf, grad_values(leaf)}); });
    z.backward(Tensor::ones({}, DType::f64));
  }
  EXPECT_EQ(a.grad().to_vector(), (std::vector<double>{0.5, 2, -1}));
  EXPECT_EQ(b.grad().to_vector(), (std::vector<double>{1, 1, 1}));
  EXPECT_EQ(c.grad().to_vector(), (std::vector<double>{1 + 3 * 0.25, -2 + 3 * 4, 3 + 3 * 1}));
  EXPECT_FALSE(u.grad().defined());

  std::map<const TensorImpl*, int> count, position;
  for (size_t i = 0; i < fired.size(); ++i) {
    ++count[fired[i].leaf];
    position[fired[i].leaf] = static_cast<int>(i);
  }
  ASSERT_EQ(fired.size(), 3u);
  EXPECT_EQ(count[&a.impl()], 1);
  EXPECT_EQ(count[&b.impl()], 1);
  EXPECT_EQ(count[&c.impl()], 1);
  EXPECT_EQ(count.count(&u.impl()), 0u);  // not in the graph: never reported
  // Final when reported: equal to .grad after the whole backward.
  for (const Firing& f : fired) {
    const Tensor* leaf = f.leaf == &a.impl() ? &a : f.leaf == &b.impl() ? &b : &c;
    EXPECT_EQ(f.grad, leaf->grad().to_vector());
  }
  // b's only consumer is next to the root, a's and c's are deeper: b first.
  EXPECT_LT(position[&b.impl()], position[&a.impl()]);
  EXPECT_LT(position[&b.impl()], position[&c.impl()]);
}

// A leaf that is also consumed by a second root of the same backward is
// reported once, after both roots' contributions are in.
TEST(GradReadyHook, SeveralRootsReportALeafOnceWithTheSum) {
  Tensor w = Tensor::from_vector({2, 3}, {2}, DType::f64).requires_grad_();
  Tensor first = sum(mul(w, w));          // d/dw = 2w
  Tensor second = sum(mul_scalar(w, 5));  // d/dw = 5, seeded with 2
  std::vector<std::vector<double>> seen;
  GradReadyHookGuard guard([&](TensorImpl& leaf) { seen.push_back(grad_values(leaf)); });
  run_backward({first, second}, {Tensor::ones({}, DType::f64), Tensor::full({}, 2.0, DType::f64)});
  ASSERT_EQ(seen.size(), 1u);
  EXPECT_EQ(seen[0], (std::vector<double>{2 * 2 + 10, 2 * 3 + 10}));
}

TEST(GradReadyHook, GuardsNestAndRestoreTheOuterHook) {
  Tensor x = Tensor::from_vector({1}, {1}, DType::f64).requires_grad_();
  int outer = 0, inner = 0;
  GradReadyHookGuard outer_guard([&](TensorImpl&) { ++outer; });
  {
    GradReadyHookGuard inner_guard([&](TensorImpl&) { ++inner; });
    sum(mul(x, x)).backward(Tensor::ones({}, DType::f64));
  }
  sum(mul(x, x)).backward(Tensor::ones({}, DType::f64));
  EXPECT_EQ(inner, 1);
  EXPECT_EQ(outer, 1);
}

}  // namespace
}  // namespace auxft
