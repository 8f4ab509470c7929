// Conv2d, BatchNorm2d, Upsample, Concat (see nn/layers.h).
#include "nn/layers.h"

#include <cmath>

#include "core/autograd/grad_mode.h"
#include "nn/frozen/builder.h"

namespace auxft::nn {

Conv2d::Conv2d(int64_t c1, int64_t c2, int64_t k, int64_t stride, int64_t padding, bool with_bias,
               Generator* gen) {
  const int64_t p = padding < 0 ? k / 2 : padding;
  params.stride = {stride, stride};
  params.padding = {p, p};
  const double bound = 1.0 / std::sqrt(static_cast<double>(c1 * k * k));
  weight = gen ? Tensor::rand({c2, c1, k, k}, *gen, -bound, bound) : Tensor::empty({c2, c1, k, k});
  register_parameter("weight", &weight);
  if (with_bias) {
    bias = gen ? Tensor::rand({c2}, *gen, -bound, bound) : Tensor::empty({c2});
    register_parameter("bias", &bias);
  }
}

Tensor Conv2d::forward_impl(const Tensor& x) {
  return conv2d(x, weight, bias, params);
}

int Conv2d::emit(frozen::Builder& b, int x) const { return emit(b, x, frozen::Act::none); }

int Conv2d::emit(frozen::Builder& b, int x, frozen::Act act) const {
  frozen::Conv c;
  c.weight = b.param("weight", weight.shape());
  if (bias.defined()) c.bias = b.param("bias", bias.shape());
  c.stride = params.stride[0];
  c.pad = params.padding[0];
  c.act = act;
  return b.add(std::move(c), {x});
}

BatchNorm2d::BatchNorm2d(int64_t c, double eps_, double momentum_) : eps(eps_), momentum(momentum_) {
  weight = Tensor::ones({c});
  bias = Tensor::zeros({c});
  running_mean = Tensor::zeros({c});
  running_var = Tensor::ones({c});
  num_batches_tracked = Tensor::zeros({}, DType::i64);
  register_parameter("weight", &weight);
  register_parameter("bias", &bias);
  register_buffer("running_mean", &running_mean);
  register_buffer("running_var", &running_var);
  register_buffer("num_batches_tracked", &num_batches_tracked);
}

Tensor BatchNorm2d::forward_impl(const Tensor& x) { return normalise(x, false); }

Tensor BatchNorm2d::forward_silu(const Tensor& x) {
  const ModuleScope scope = enter_scope();
  return normalise(x, true);
}

Tensor BatchNorm2d::normalise(const Tensor& x, bool then_silu) {
  const bool training = is_training();
  Tensor y = then_silu ? batch_norm_silu(x, weight, bias, running_mean, running_var, training, momentum, eps)
                       : batch_norm2d(x, weight, bias, running_mean, running_var, training, momentum, eps);
  if (training) num_batches_tracked.data<int64_t>()[0] += 1;
  return y;
}

Tensor Upsample::forward_impl(const Tensor& x) {
  return upsample_nearest2d(x, scale_);
}

int Upsample::emit(frozen::Builder& b, int x) const { return b.add(frozen::Upsample{scale_}, {x}); }

Tensor Concat::forward_impl(const std::vector<Tensor>& xs) {
  return concat(xs, 1);
}

int Concat::emit(frozen::Builder& b, const std::vector<int>& xs) const { return b.add(frozen::Concat{}, xs); }

}  // namespace auxft::nn
