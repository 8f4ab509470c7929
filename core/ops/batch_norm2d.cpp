// Batch normalisation over (N, H, W) per channel, as torch.nn.functional.batch_norm.
//
//   training:  mean_c = 1/M sum_{n,h,w} x,   var_c = 1/M sum (x - mean_c)^2   (biased), M = N*H*W
//              rstd_c = 1 / sqrt(var_c + eps),  xhat = (x - mean_c) * rstd_c
//              out    = weight_c * xhat + bias_c
//              running_mean = (1-momentum) running_mean + momentum mean_c            (in place)
//              running_var  = (1-momentum) running_var  + momentum var_c * M/(M-1)   (unbiased)
//   eval:      the same with mean_c = running_mean_c, var_c = running_var_c (no update).
//
// VJP (derivation in docs/derivations/batch_norm2d.md), sums over (n,h,w) of channel c:
//   x (training): dx     += weight_c * rstd_c * (dout - sum(dout)/M - xhat * sum(dout*xhat)/M)
//   x (eval):     dx     += weight_c * rstd_c * dout          (mean/var are constants)
//   weight:       dweight_c += sum(dout * xhat)
//   bias:         dbias_c   += sum(dout)
//   running_mean/var: no gradient (buffers).
// Saves: x (contiguous alias), per-channel mean and rstd and the weight values,
// all copied at forward time (later optimizer steps or running-stat updates do
// not change what backward sees).
// Shapes: x, out (N,C,H,W); weight, bias, running_mean, running_var (C); any of
// weight/bias may be undefined (= 1 / 0).
//
// Hot path: one parallel_for over channels; each channel accumulates its
// statistics in double in one pass over its N planes (shifted sums in lane
// partials, bn::channel_stats in batch_norm_common.h) and normalises them
// right after, while the planes are still in cache. Per-channel order is
// fixed, so results do not depend on the thread count. YOLOv8's Conv blocks
// use the fused batch_norm_silu (batch_norm_silu.cpp), same numerics.
#include <cmath>
#include <vector>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/ops/batch_norm_common.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

constexpr const char* kOp = "batch_norm2d";

// out[n,c,:] = (x[n,c,:] - mean_c) * scale_c + shift_c, scale_c = w_c * rstd_c, shift_c = b_c.
template <typename T>
void normalise_channel(T* out, const T* x, int64_t N, int64_t C, int64_t HW, int64_t c, double mean,
                       double scale, double shift) {
  const T m = static_cast<T>(mean), s = static_cast<T>(scale), b = static_cast<T>(shift);
  for (int64_t n = 0; n < N; ++n) {
    const T* p = x + (n * C + c) * HW;
    T* o = out + (n * C + c) * HW;
    for (int64_t i = 0; i < HW; ++i) o[i] = (p[i] - m) * s + b;
  }
}

// x, out (N,C,HW); w, b (C) or null. Training: fills mean, var (biased) and
// rstd per channel from the batch. Eval: mean and rstd are given.
template <typename T>
void batch_norm2d_forward(T* out, double* mean, double* var, double* rstd, const T* x, const T* w,
                          const T* b, int64_t N, int64_t C, int64_t HW, bool training, double eps) {
  parallel_for(C, 4 * N * HW, [&](int64_t lo, int64_t hi) {
    for (int64_t c = lo; c < hi; ++c) {
      if (training) {
        bn::channel_stats(x, N, C, HW, c, mean[c], var[c]);
        rstd[c] = 1.0 / std::sqrt(var[c] + eps);
      }
      const double wc = w ? static_cast<double>(w[c]) : 1.0;
      const double bc = b ? static_cast<double>(b[c]) : 0.0;
      normalise_channel(out, x, N, C, HW, c, mean[c], wc * rstd[c], bc);
    }
  });
}

// dout, x, dx (N,C,HW); dw, db (C) or null; mean, rstd, w (C) (w null = 1).
// Per channel: two sums in double, then dx in a second pass. Deterministic.
template <typename T>
void batch_norm2d_backward(T* dx, T* dw, T* db, const T* dout, const T* x, const double* mean,
                           const double* rstd, const double* w, int64_t N, int64_t C, int64_t HW,
                           bool training) {
  const double M = static_cast<double>(N * HW);
  parallel_for(C, 6 * N * HW, [&](int64_t lo, int64_t hi) {
    for (int64_t c = lo; c < hi; ++c) {
      bn::LaneSums sums;  // a: sum(dout), b: sum(dout * (x - mean))
      const double mc = mean[c];
      for (int64_t n = 0; n < N; ++n) {
        const T* g = dout + (n * C + c) * HW;
        const T* p = x + (n * C + c) * HW;
        bn::for_each_lane(HW, [&](int64_t i, int l) {
          sums.a[l] += static_cast<double>(g[i]);
          sums.b[l] += static_cast<double>(g[i]) * (static_cast<double>(p[i]) - mc);
        });
      }
      const double sum_g = sums.total_a(), sum_gxm = sums.total_b();
      if (db) db[c] += static_cast<T>(sum_g);
      if (dw) dw[c] += static_cast<T>(sum_gxm * rstd[c]);
      if (!dx) continue;
      const double k = (w ? w[c] : 1.0) * rstd[c];
      // training: dx = k * (g - sum_g/M - (x - mean) * rstd^2 * sum_gxm/M); eval: dx = k * g.
      const double a = training ? sum_g / M : 0.0;
      const double bcoef = training ? rstd[c] * rstd[c] * sum_gxm / M : 0.0;
      for (int64_t n = 0; n < N; ++n) {
        const T* g = dout + (n * C + c) * HW;
        const T* p = x + (n * C + c) * HW;
        T* d = dx + (n * C + c) * HW;
        for (int64_t i = 0; i < HW; ++i)
          d[i] += static_cast<T>(k * (static_cast<double>(g[i]) - a - (static_cast<double>(p[i]) - mc) * bcoef));
      }
    }
  });
}

// Holds copies of the statistics, not the running buffers: those change
// again at the next training forward, before this node's backward may run.
struct BatchNorm2dNode : Node {
  Tensor x;  // contiguous alias of the input
  std::vector<double> mean, rstd, weight;  // weight empty when undefined (= 1)
  bool training = true;

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    const Shape& s = x.shape();
    const int64_t N = s[0], C = s[1], HW = s[2] * s[3];
    // The engine hands contiguous cotangents; copy defensively if not.
    const Tensor g = dout[0].is_contiguous() ? dout[0] : dout[0].contiguous_copy();
    dispatch_float(name(), x.dtype(), [&](auto tag) {
      using T = decltype(tag);
      // Undefined slots (input needs no grad) are skipped by the kernel.
      T* dx = dinp[0].defined() ? dinp[0].data<T>() : nullptr;
      T* dw = dinp[1].defined() ? dinp[1].data<T>() : nullptr;
      T* db = dinp[2].defined() ? dinp[2].data<T>() : nullptr;
      batch_norm2d_backward<T>(dx, dw, db, g.data<T>(), x.data<T>(), mean.data(), rstd.data(),
                               weight.empty() ? nullptr : weight.data(), N, C, HW, training);
    });
  }
  void release_saved() override {
    x = Tensor();
    mean = rstd = weight = {};
  }
};

}  // namespace

// Requires: x (N,C,H,W) floating; weight, bias, running_* (C) of x's dtype or
// undefined; eval mode needs both running stats; training needs N*H*W > 1.
// Ensures: a fresh contiguous output; in training mode the defined running
// stats have been updated in place (also under NoGradGuard, as torch does).
Tensor batch_norm2d(const Tensor& x_in, const Tensor& weight, const Tensor& bias,
                    const Tensor& running_mean, const Tensor& running_var, bool training,
                    double momentum, double eps) {
  bn::Prepared p = bn::prepare(kOp, x_in, weight, bias, running_mean, running_var, training, eps);
  Tensor out = Tensor::empty(p.x.shape(), p.x.dtype());
  dispatch_float(kOp, p.x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    batch_norm2d_forward<T>(out.data<T>(), p.mean.data(), p.var.data(), p.rstd.data(), p.x.data<T>(),
                            p.w.defined() ? p.w.data<T>() : nullptr, p.b.defined() ? p.b.data<T>() : nullptr,
                            p.N, p.C, p.HW, training, eps);
  });
  // Update after normalising: the batch statistics are the ones just used.
  if (training) bn::update_running(p, running_mean, running_var, momentum);

  // Running stats are buffers, never inputs of the node.
  if (needs_grad({&x_in, &weight, &bias})) {
    auto node = record_node<BatchNorm2dNode>(OpId::BatchNorm2d, {&x_in, &weight, &bias}, out);
    node->x = p.x.detach();
    node->mean = std::move(p.mean);
    node->rstd = std::move(p.rstd);
    node->weight = bn::channel_values(weight);
    node->training = training;
  }
  return out;
}

}  // namespace auxft
