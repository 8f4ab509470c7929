// Conv = SiLU(BN(conv2d(x))) (see nn/conv.h).
#include "nn/conv.h"

#include "nn/frozen/builder.h"

namespace auxft::nn {

Conv::Conv(int64_t c1, int64_t c2, int64_t k, int64_t stride, Generator* gen) {
  conv = register_module("conv", std::make_shared<Conv2d>(c1, c2, k, stride, -1, false, gen));
  bn = register_module("bn", std::make_shared<BatchNorm2d>(c2));
}

// BN and SiLU as one fused op (batch_norm_silu: one pass over memory each
// way, no stored BN output), bitwise the same forward as silu(bn(y)).
Tensor Conv::forward_impl(const Tensor& x) {
  return bn->forward_silu(conv->forward(x));
}

int Conv::emit(frozen::Builder& b, int x) const {
  frozen::Conv c;
  c.weight = b.param("conv.weight", conv->weight.shape());
  c.bias = b.param("conv.bias", {conv->weight.size(0)});  // the folded BatchNorm
  c.stride = conv->params.stride[0];
  c.pad = conv->params.padding[0];
  c.act = frozen::Act::silu;
  return b.add(std::move(c), {x});
}

}  // namespace auxft::nn
