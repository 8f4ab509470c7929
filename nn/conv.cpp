// Conv = SiLU(BN(conv2d(x))) (see nn/conv.h).
#include "nn/conv.h"

namespace auxft::nn {

Conv::Conv(int64_t c1, int64_t c2, int64_t k, int64_t stride, Generator* gen) {
  conv = register_module("conv", std::make_shared<Conv2d>(c1, c2, k, stride, -1, false, gen));
  bn = register_module("bn", std::make_shared<BatchNorm2d>(c2));
}

Tensor Conv::forward_impl(const Tensor& x) {
  return silu(bn->forward(conv->forward(x)));
}

}  // namespace auxft::nn
