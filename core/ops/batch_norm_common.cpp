// Shared batch-norm pieces (see batch_norm_common.h).
#include "core/ops/batch_norm_common.h"

#include <cmath>
#include <string>

namespace auxft::bn {
namespace {

// A per-channel tensor must be (C) with x's dtype; undefined is allowed.
void check_channel_tensor(const char* op, const Tensor& t, const char* what, const Tensor& x) {
  if (!t.defined()) return;
  if (t.dim() != 1 || t.shape()[0] != x.shape()[1])
    shape_error(op, std::string(what) + " has shape " + shape_str(t.shape()) + ", expected [" +
                        std::to_string(x.shape()[1]) + "] for x " + shape_str(x.shape()));
  if (t.dtype() != x.dtype())
    shape_error(op, std::string(what) + " is " + dtype_name(t.dtype()) + " " + shape_str(t.shape()) +
                        " but x is " + dtype_name(x.dtype()) + " " + shape_str(x.shape()));
}

// r = (1 - momentum) * r + momentum * batch, through r's strides.
template <typename T>
void blend_into(const Tensor& r, const std::vector<double>& batch, double momentum) {
  T* p = r.data<T>();
  const int64_t st = r.strides()[0];
  for (size_t c = 0; c < batch.size(); ++c) {
    T& v = p[static_cast<int64_t>(c) * st];
    v = static_cast<T>((1.0 - momentum) * static_cast<double>(v) + momentum * batch[c]);
  }
}

Tensor contiguous_or_undefined(const Tensor& t) {
  return t.defined() && !t.is_contiguous() ? t.contiguous_copy() : t;
}

}  // namespace

std::vector<double> channel_values(const Tensor& t) { return t.defined() ? t.to_vector() : std::vector<double>{}; }

Prepared prepare(const char* op, const Tensor& x_in, const Tensor& weight, const Tensor& bias,
                 const Tensor& running_mean, const Tensor& running_var, bool training, double eps) {
  if (x_in.dim() != 4) shape_error(op, "x must be (N,C,H,W), got " + shape_str(x_in.shape()));
  check_channel_tensor(op, weight, "weight", x_in);
  check_channel_tensor(op, bias, "bias", x_in);
  check_channel_tensor(op, running_mean, "running_mean", x_in);
  check_channel_tensor(op, running_var, "running_var", x_in);
  if (!(eps >= 0.0)) shape_error(op, "eps must be >= 0, got " + std::to_string(eps));
  const Shape& s = x_in.shape();
  Prepared p;
  p.N = s[0];
  p.C = s[1];
  p.HW = s[2] * s[3];
  // The unbiased running variance divides by M - 1 (torch raises here too).
  if (training && p.N * p.HW <= 1)
    shape_error(op, "expected more than 1 value per channel when training, got x " + shape_str(s));
  if (!training && (!running_mean.defined() || !running_var.defined()))
    shape_error(op, "eval mode needs running_mean and running_var (x " + shape_str(s) + ")");
  p.x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  p.w = contiguous_or_undefined(weight);
  p.b = contiguous_or_undefined(bias);
  p.mean.assign(p.C, 0.0);
  p.var.assign(p.C, 0.0);
  p.rstd.assign(p.C, 0.0);
  if (!training) {
    p.mean = channel_values(running_mean);
    p.var = channel_values(running_var);
    for (int64_t c = 0; c < p.C; ++c) p.rstd[c] = 1.0 / std::sqrt(p.var[c] + eps);
  }
  return p;
}

void update_running(const Prepared& p, const Tensor& running_mean, const Tensor& running_var, double momentum) {
  const double M = static_cast<double>(p.N * p.HW);
  std::vector<double> var_unbiased(p.C);
  for (int64_t c = 0; c < p.C; ++c) var_unbiased[c] = p.var[c] * (M / (M - 1.0));
  dispatch_float("batch_norm", p.x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    if (running_mean.defined()) blend_into<T>(running_mean, p.mean, momentum);
    if (running_var.defined()) blend_into<T>(running_var, var_unbiased, momentum);
  });
}

}  // namespace auxft::bn
