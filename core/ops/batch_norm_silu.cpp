// silu(batch_norm2d(x)) as one op: YOLOv8's Conv block (conv -> BN -> SiLU)
// without the BN output ever reaching memory.
//
//   forward:  y = (x - mean_c) * scale_c + shift_c     (batch_norm2d, same statistics,
//             out = y * s,  s = sigmoid(y)               running-stat update and rounding)
//   VJP, per channel c, M = N*H*W, dy = dout * s * (1 + y * (1 - s))  (silu's VJP at y):
//   x (training): dx += weight_c * rstd_c * (dy - sum(dy)/M - xhat * sum(dy*xhat)/M)
//   x (eval):     dx += weight_c * rstd_c * dy
//   weight:       dweight_c += sum(dy * xhat)
//   bias:         dbias_c   += sum(dy)
//   running_mean/var: no gradient (buffers).
// Saves: x (contiguous alias) and per-channel mean, rstd, weight, bias (copies,
// so later optimizer steps or running-stat updates do not change backward).
// y and s are recomputed from x in backward: the unfused chain kept the whole
// BN output alive for silu's backward; this op keeps nothing but x.
// Shapes: x, out (N,C,H,W); weight, bias, running_* (C); weight/bias may be
// undefined (= 1 / 0). Argument rules are batch_norm2d's.
//
// Numerics: bitwise batch_norm2d's normalisation followed by silu's kernel
// (the same expressions in the same dtype), and the same double sums (lane
// partials, batch_norm_common.h), so fused and unfused agree to the last bit
// in the forward and to double rounding of the sums in the backward.
//
// Backward per channel: pass 1 recomputes y and s from x, forms dy, keeps it in
// a per-thread scratch of one channel (N*H*W values) and takes both sums; pass
// 2 writes dx from dy and x. Keeping dy measured ~25 % faster than computing
// the sigmoid a second time in pass 2 (docs/performance.md).
#include <cmath>
#include <vector>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/kernels/stable_sigmoid.h"
#include "core/ops/batch_norm_common.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

constexpr const char* kOp = "batch_norm_silu";

// The per-channel affine map of the forward, rounded to T once, as batch_norm2d does.
template <typename T>
struct ChannelAffine {
  T m, s, b;
  ChannelAffine(double mean, double rstd, double w, double bias)
      : m(static_cast<T>(mean)), s(static_cast<T>(w * rstd)), b(static_cast<T>(bias)) {}
  T operator()(T x) const { return (x - m) * s + b; }
};

// silu's VJP at y (the same expression as activation.cpp's silu_backward).
template <typename T>
inline T silu_grad(T g, T y) {
  const T s = stable_sigmoid(y);
  return g * s * (T(1) + y * (T(1) - s));
}

// x, out (N,C,HW); w, b (C) or null. Training: fills mean, var (biased) and
// rstd per channel from the batch; eval: mean and rstd are given.
template <typename T>
void batch_norm_silu_forward(T* __restrict out, double* mean, double* var, double* rstd, const T* __restrict x,
                             const T* w, const T* b, int64_t N, int64_t C, int64_t HW, bool training,
                             double eps) {
  parallel_for(C, 24 * N * HW, [&](int64_t lo, int64_t hi) {
    for (int64_t c = lo; c < hi; ++c) {
      if (training) {
        bn::channel_stats(x, N, C, HW, c, mean[c], var[c]);
        rstd[c] = 1.0 / std::sqrt(var[c] + eps);
      }
      const ChannelAffine<T> f(mean[c], rstd[c], w ? static_cast<double>(w[c]) : 1.0,
                               b ? static_cast<double>(b[c]) : 0.0);
      for (int64_t n = 0; n < N; ++n) {
        const T* __restrict p = x + (n * C + c) * HW;
        T* __restrict o = out + (n * C + c) * HW;
        for (int64_t i = 0; i < HW; ++i) {
          const T y = f(p[i]);
          o[i] = y * stable_sigmoid(y);
        }
      }
    }
  });
}

// One thread's buffer for dy of one channel (N*HW values), kept between calls
// so that the hot path neither allocates nor faults in fresh pages.
template <typename T>
T* channel_scratch(int64_t n) {
  thread_local std::vector<T> buf;
  if (static_cast<int64_t>(buf.size()) < n) buf.resize(static_cast<size_t>(n));
  return buf.data();
}

// dout, x, dx (N,C,HW); dw, db (C) or null; mean, rstd (C); w, b (C) doubles or
// null (= 1 / 0). Deterministic: per channel, fixed-order sums.
template <typename T>
void batch_norm_silu_backward(T* __restrict dx, T* dw, T* db, const T* __restrict dout, const T* __restrict x,
                              const double* mean, const double* rstd, const double* w, const double* b,
                              int64_t N, int64_t C, int64_t HW, bool training) {
  const double M = static_cast<double>(N * HW);
  parallel_for(C, 40 * N * HW, [&](int64_t lo, int64_t hi) {
    T* __restrict dys = channel_scratch<T>(N * HW);
    for (int64_t c = lo; c < hi; ++c) {
      const double wc = w ? w[c] : 1.0, mc = mean[c];
      const ChannelAffine<T> f(mc, rstd[c], wc, b ? b[c] : 0.0);
      bn::LaneSums sums;  // a: sum(dy), b: sum(dy * (x - mean))
      for (int64_t n = 0; n < N; ++n) {
        const T* g = dout + (n * C + c) * HW;
        const T* p = x + (n * C + c) * HW;
        T* dy_n = dys + n * HW;
        bn::for_each_lane(HW, [&](int64_t i, int l) {
          dy_n[i] = silu_grad(g[i], f(p[i]));
          const double dy = static_cast<double>(dy_n[i]);
          sums.a[l] += dy;
          sums.b[l] += dy * (static_cast<double>(p[i]) - mc);
        });
      }
      const double sum_g = sums.total_a(), sum_gxm = sums.total_b();
      if (db) db[c] += static_cast<T>(sum_g);
      if (dw) dw[c] += static_cast<T>(sum_gxm * rstd[c]);
      if (!dx) continue;
      const double k = wc * rstd[c];
      // training: dx = k * (dy - sum_g/M - (x - mean) * rstd^2 * sum_gxm/M); eval: dx = k * dy.
      const double a = training ? sum_g / M : 0.0;
      const double bcoef = training ? rstd[c] * rstd[c] * sum_gxm / M : 0.0;
      for (int64_t n = 0; n < N; ++n) {
        const T* __restrict dy = dys + n * HW;
        const T* __restrict p = x + (n * C + c) * HW;
        T* __restrict d = dx + (n * C + c) * HW;
        for (int64_t i = 0; i < HW; ++i)
          d[i] += static_cast<T>(k * (static_cast<double>(dy[i]) - a - (static_cast<double>(p[i]) - mc) * bcoef));
      }
    }
  });
}

struct BatchNormSiluNode : Node {
  Tensor x;  // contiguous alias of the input
  std::vector<double> mean, rstd, weight, bias;  // weight/bias empty when undefined (= 1 / 0)
  bool training = true;

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    const Shape& s = x.shape();
    const int64_t N = s[0], C = s[1], HW = s[2] * s[3];
    const Tensor g = dout[0].is_contiguous() ? dout[0] : dout[0].contiguous_copy();
    dispatch_float(name(), x.dtype(), [&](auto tag) {
      using T = decltype(tag);
      // Undefined slots (input needs no grad) are skipped by the kernel.
      T* dx = dinp[0].defined() ? dinp[0].data<T>() : nullptr;
      T* dw = dinp[1].defined() ? dinp[1].data<T>() : nullptr;
      T* db = dinp[2].defined() ? dinp[2].data<T>() : nullptr;
      batch_norm_silu_backward<T>(dx, dw, db, g.data<T>(), x.data<T>(), mean.data(), rstd.data(),
                                  weight.empty() ? nullptr : weight.data(), bias.empty() ? nullptr : bias.data(),
                                  N, C, HW, training);
    });
  }
  void release_saved() override {
    x = Tensor();
    mean = rstd = weight = bias = {};
  }
};

}  // namespace

// Requires/ensures: as batch_norm2d (ops.h), the output being silu of its output.
Tensor batch_norm_silu(const Tensor& x_in, const Tensor& weight, const Tensor& bias, const Tensor& running_mean,
                       const Tensor& running_var, bool training, double momentum, double eps) {
  bn::Prepared p = bn::prepare(kOp, x_in, weight, bias, running_mean, running_var, training, eps);
  Tensor out = Tensor::empty(p.x.shape(), p.x.dtype());
  dispatch_float(kOp, p.x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    batch_norm_silu_forward<T>(out.data<T>(), p.mean.data(), p.var.data(), p.rstd.data(), p.x.data<T>(),
                               p.w.defined() ? p.w.data<T>() : nullptr, p.b.defined() ? p.b.data<T>() : nullptr,
                               p.N, p.C, p.HW, training, eps);
  });
  if (training) bn::update_running(p, running_mean, running_var, momentum);

  if (needs_grad({&x_in, &weight, &bias})) {
    auto node = record_node<BatchNormSiluNode>(OpId::BatchNormSilu, {&x_in, &weight, &bias}, out);
    node->x = p.x.detach();
    node->mean = std::move(p.mean);
    node->rstd = std::move(p.rstd);
    node->weight = bn::channel_values(weight);
    node->bias = bn::channel_values(bias);
    node->training = training;
  }
  return out;
}

}  // namespace auxft
