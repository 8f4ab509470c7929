// What batch_norm2d and the fused batch_norm_silu share: argument checks, the
// per-channel statistics kernel, lane-split double sums and the running-stat
// update. Internal to core/ops (not part of the public op API).
//
// Numerics policy (both ops): per-channel sums in double, the normalisation
// (x - mean) * scale + shift in the tensor's dtype with mean/scale/shift
// rounded once per channel, the input gradient per element in double. Sums
// run in kLanes interleaved partials (lane l takes the elements i of each
// plane with i % kLanes == l), combined in a fixed order at the end: the
// compiler can then vectorise them, and the result depends only on the
// shape, never on the thread count (channels are split across threads).
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

#include "core/tensor.h"

namespace auxft::bn {

constexpr int kLanes = 16;

// Two running double sums held in kLanes partials each.
struct LaneSums {
  double a[kLanes] = {}, b[kLanes] = {};
  // Fixed-order combination (pairwise over the lanes).
  static double total(const double* v) {
    double t[kLanes];
    for (int l = 0; l < kLanes; ++l) t[l] = v[l];
    for (int w = kLanes / 2; w >= 1; w /= 2)
      for (int l = 0; l < w; ++l) t[l] += t[l + w];
    return t[0];
  }
  double total_a() const { return total(a); }
  double total_b() const { return total(b); }
};

// Calls f(i, l) for i in [0, HW) with lane l = i % kLanes, in blocks of
// kLanes (the inner loop is what the compiler vectorises) and then the tail.
template <typename F>
inline void for_each_lane(int64_t HW, F&& f) {
  int64_t i = 0;
  for (; i + kLanes <= HW; i += kLanes)
    for (int l = 0; l < kLanes; ++l) f(i + l, l);
  for (int l = 0; i < HW; ++i, ++l) f(i, l);
}

// Mean and biased variance of channel c of x (N,C,HW), in double. The sums are
// of (x - K) with K the channel's first element ("shifted data" algorithm):
// one pass like sum/sum-of-squares, without its catastrophic cancellation
// when |mean| >> std (exact for constant channels).
template <typename T>
void channel_stats(const T* x, int64_t N, int64_t C, int64_t HW, int64_t c, double& mean, double& var) {
  const double K = static_cast<double>(x[c * HW]);
  LaneSums s;
  for (int64_t n = 0; n < N; ++n) {
    const T* p = x + (n * C + c) * HW;
    for_each_lane(HW, [&](int64_t i, int l) {
      const double d = static_cast<double>(p[i]) - K;
      s.a[l] += d;
      s.b[l] += d * d;
    });
  }
  const double M = static_cast<double>(N * HW);
  const double dm = s.total_a() / M;
  mean = K + dm;
  var = std::max(0.0, s.total_b() / M - dm * dm);
}

// The checked, contiguous inputs of a batch-norm op and its per-channel
// statistics: from the running buffers in eval mode (read once, so the node
// keeps the values this forward used), to be filled by the kernel in training.
struct Prepared {
  Tensor x, w, b;  // contiguous; w/b undefined = 1 / 0
  int64_t N = 0, C = 0, HW = 0;
  std::vector<double> mean, var, rstd;
};

// Requires: x (N,C,H,W); weight, bias, running_* (C) of x's dtype or
// undefined; eval needs both running stats; training needs N*H*W > 1. Throws
// std::invalid_argument "<op>: ..." naming the shapes otherwise.
Prepared prepare(const char* op, const Tensor& x, const Tensor& weight, const Tensor& bias,
                 const Tensor& running_mean, const Tensor& running_var, bool training, double eps);

// running = (1 - momentum) running + momentum batch, mean and unbiased
// variance (var * M/(M-1)), for whichever buffers are defined.
void update_running(const Prepared& p, const Tensor& running_mean, const Tensor& running_var, double momentum);

// Values of a (C) tensor as doubles; empty when undefined.
std::vector<double> channel_values(const Tensor& t);

}  // namespace auxft::bn
