// The tape: accumulation into leaves, no-grad scope, detach, deep graphs,
// graph freed after backward.
#include <gtest/gtest.h>

#include "core/autograd/grad_mode.h"
#include "core/autograd/tape.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

TEST(Autograd, chain_and_accumulation) {
  Tensor x = Tensor::from_vector({1, 2, 3}, {3}, DType::f64).requires_grad_();
  Tensor y = mul(x, x);           // x^2
  Tensor z = add(y, x);           // x^2 + x
  z.backward(Tensor::ones({3}, DType::f64));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<double>{3, 5, 7}));
  // A second graph accumulates into .grad.
  mul(x, x).backward(Tensor::ones({3}, DType::f64));
  EXPECT_EQ(x.grad().to_vector(), (std::vector<double>{5, 9, 13}));
  x.zero_grad();
  EXPECT_FALSE(x.grad().defined());
}

TEST(Autograd, no_grad_scope_and_detach) {
  Tensor x = Tensor::ones({2}).requires_grad_();
  {
    NoGradGuard g;
    Tensor y = mul(x, x);
    EXPECT_FALSE(y.requires_grad());
    EXPECT_EQ(y.grad_fn(), nullptr);
  }
  Tensor y = mul(x, x);
  EXPECT_TRUE(y.requires_grad());
  Tensor d = y.detach();
  EXPECT_FALSE(d.requires_grad());
  EXPECT_EQ(d.impl().storage, y.impl().storage);
  EXPECT_THROW(d.backward(Tensor::ones({2})), std::invalid_argument);
}

TEST(Autograd, deep_graph_does_not_overflow_the_stack) {
  Tensor x = Tensor::ones({1}, DType::f64).requires_grad_();
  Tensor y = x;
  for (int i = 0; i < 200000; ++i) y = add(y, x);
  y.backward(Tensor::ones({1}, DType::f64));
  EXPECT_EQ(x.grad().item(), 200001.0);
}

TEST(Autograd, graph_is_freed_after_backward) {
  Tensor x = Tensor::ones({2}, DType::f64).requires_grad_();
  Tensor y = mul(x, x);
  y.backward(Tensor::ones({2}, DType::f64));
  EXPECT_TRUE(y.grad_fn()->released);
  EXPECT_TRUE(y.grad_fn()->inputs.empty());
  EXPECT_THROW(y.backward(Tensor::ones({2}, DType::f64)), std::runtime_error);
}

TEST(Autograd, module_scope_names_nodes) {
  Tensor x = Tensor::ones({2}).requires_grad_();
  Tensor y;
  {
    ModuleScope a("model.2");
    ModuleScope b("cv1");
    y = mul(x, x);
  }
  EXPECT_EQ(y.grad_fn()->module_path, "model.2.cv1");
  EXPECT_NE(dump_graph(y).find("model.2.cv1  mul  core/ops/binary.cpp"), std::string::npos);
}

TEST(Autograd, multiple_roots) {
  Tensor x = Tensor::from_vector({2}, {1}, DType::f64).requires_grad_();
  Tensor a = mul(x, x), b = add(x, x);
  run_backward({a, b}, {Tensor::ones({1}, DType::f64), Tensor::full({1}, 3.0, DType::f64)});
  EXPECT_EQ(x.grad().item(), 4.0 + 6.0);
}

}  // namespace
}  // namespace auxft
