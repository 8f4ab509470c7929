// The stateful building blocks under Conv and Detect, named as torch.nn's
// (Conv2d: weight [, bias]; BatchNorm2d: weight, bias, running_mean,
// running_var, num_batches_tracked), plus the stateless Upsample and Concat
// that occupy YOLOv8 layer slots. No hand-written backward anywhere: the tape
// differentiates conv2d, batch_norm2d, upsample_nearest2d and concat.
#pragma once

#include <cstdint>
#include <vector>

#include "core/ops/ops.h"
#include "core/random.h"
#include "nn/module.h"

namespace auxft::nn {

// Kaiming-uniform with a = sqrt(5) (torch's Conv2d default):
// U(-1/sqrt(fan_in), +1/sqrt(fan_in)) for the weight and the bias.
// gen == nullptr leaves the tensors uninitialised (for shape-only models,
// e.g. parameter counting or a model about to be loaded from a file).
class Conv2d : public UnaryModule, public FreezableUnary {
 public:
  // padding < 0 means "auto": k / 2 (ultralytics autopad, dilation 1).
  Conv2d(int64_t c1, int64_t c2, int64_t k, int64_t stride = 1, int64_t padding = -1, bool bias = false,
         Generator* gen = nullptr);
  // One conv node: <path>.weight [, <path>.bias], no activation / then `act`.
  int emit(frozen::Builder& b, int x) const override;
  int emit(frozen::Builder& b, int x, frozen::Act act) const;

  Tensor weight;  // [c2, c1, k, k]
  Tensor bias;    // [c2] or undefined
  Conv2dParams params;

 private:
  Tensor forward_impl(const Tensor& x) override;
};

// BatchNorm2d with ultralytics' settings (eps 1e-3, momentum 0.03): training
// normalises with batch statistics and updates the running ones in place
// (unbiased variance), eval uses the running statistics.
class BatchNorm2d : public UnaryModule {
 public:
  explicit BatchNorm2d(int64_t c, double eps = 1e-3, double momentum = 0.03);
  // silu(forward(x)) as the one fused op batch_norm_silu, under this module's path.
  Tensor forward_silu(const Tensor& x);

  Tensor weight, bias;                    // gamma = 1, beta = 0
  Tensor running_mean, running_var;       // 0 and 1
  Tensor num_batches_tracked;             // i64 scalar, counts training forwards
  double eps, momentum;

 private:
  Tensor forward_impl(const Tensor& x) override;
  Tensor normalise(const Tensor& x, bool then_silu);
};

// nn.Upsample(scale_factor=2, mode='nearest').
class Upsample : public UnaryModule, public FreezableUnary {
 public:
  explicit Upsample(int64_t scale = 2) : scale_(scale) {}
  int emit(frozen::Builder& b, int x) const override;

 private:
  Tensor forward_impl(const Tensor& x) override;
  int64_t scale_;
};

// Concat along the channel dim, inputs in the yaml's `from` order.
class Concat : public ForwardModule<Tensor(const std::vector<Tensor>&)> {
 public:
  int emit(frozen::Builder& b, const std::vector<int>& xs) const;

 private:
  Tensor forward_impl(const std::vector<Tensor>& xs) override;
};

}  // namespace auxft::nn
