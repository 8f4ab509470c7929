// Conv2d, BatchNorm2d, Upsample, Concat (see nn/layers.h).
#include "nn/layers.h"

#include <cmath>

#include "core/autograd/grad_mode.h"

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

Tensor BatchNorm2d::forward_impl(const Tensor& x) {
  const bool training = is_training();
  Tensor y = batch_norm2d(x, weight, bias, running_mean, running_var, training, momentum, eps);
  if (training) num_batches_tracked.data<int64_t>()[0] += 1;
  return y;
}

Tensor Upsample::forward_impl(const Tensor& x) {
  return upsample_nearest2d(x, scale_);
}

Tensor Concat::forward_impl(const std::vector<Tensor>& xs) {
  return concat(xs, 1);
}

}  // namespace auxft::nn
