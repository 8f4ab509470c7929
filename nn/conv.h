// Conv: ultralytics' basic block, Conv2d (no bias, auto padding k/2) ->
// BatchNorm2d (eps 1e-3, momentum 0.03) -> SiLU. State-dict children "conv"
// and "bn", so a Conv named P owns P.conv.weight and P.bn.{weight, bias,
// running_mean, running_var, num_batches_tracked}.
//
// No hand-written backward: gradients flow through the tape over conv2d and
// the fused batch_norm_silu (= silu(batch_norm2d)). Checked by
// tests/nn/modules_grad_test.cpp.
#pragma once

#include <memory>

#include "nn/layers.h"

namespace auxft::nn {

class Conv : public UnaryModule, public FreezableUnary {
 public:
  Conv(int64_t c1, int64_t c2, int64_t k = 1, int64_t stride = 1, Generator* gen = nullptr);
  // One conv node, BatchNorm folded (<path>.conv.weight, <path>.conv.bias), then SiLU.
  int emit(frozen::Builder& b, int x) const override;

  std::shared_ptr<Conv2d> conv;
  std::shared_ptr<BatchNorm2d> bn;

 private:
  Tensor forward_impl(const Tensor& x) override;
};

}  // namespace auxft::nn
