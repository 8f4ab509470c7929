// Activations (y = op(x), g = dout, s = sigmoid(x), Phi/phi = standard normal cdf/pdf):
//
//   sigmoid(x)  y = 1 / (1 + e^-x)       x: dx += g * y * (1 - y)             saves: y
//   silu(x)     y = x * s                x: dx += g * s * (1 + x * (1 - s))   saves: x (s recomputed)
//   relu(x)     y = max(x, 0)            x: dx += g * [y > 0]  (0 at x = 0)   saves: y
//   gelu(x)     y = x * Phi(x)           x: dx += g * (Phi(x) + x * phi(x))   saves: x
//               Phi(x) = erfc(-x / sqrt 2) / 2 (exact form, as torch's default)
//
// Shapes: x (any), out (x's shape, contiguous).
//
// SiLU runs after every conv of YOLOv8 (~1e8 elements per training step), so
// these loops are flat, parallel and written to vectorise. sigmoid never
// overflows (core/kernels/stable_sigmoid.h). YOLOv8's Conv blocks call the
// fused batch_norm_silu instead (core/ops/batch_norm_silu.cpp); this silu
// serves the other callers. silu saves only x (its input, usually already
// alive as the BN output) and recomputes s in backward instead of keeping a
// second activation-sized buffer; sigmoid and relu save their output, which
// the next layer keeps anyway.
#include <bit>
#include <cmath>
#include <cstdint>

#include "core/autograd/tape.h"
#include "core/kernels/gelu_f32.h"
#include "core/kernels/parallel.h"
#include "core/kernels/stable_sigmoid.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

// ---- raw kernels: contiguous arrays of n elements ----------------------
// Shapes: out, x, y, dout, dx all (n). Each parallel_for block owns a
// contiguous range, so every element is written once (deterministic).

template <typename T>
void sigmoid_forward(T* __restrict out, const T* __restrict x, int64_t n) {
  parallel_for(n, 8, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) out[i] = stable_sigmoid(x[i]);
  });
}

template <typename T>
void sigmoid_backward(T* __restrict dx, const T* __restrict dout, const T* __restrict y, int64_t n) {
  parallel_for(n, 2, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) dx[i] += dout[i] * y[i] * (T(1) - y[i]);
  });
}

template <typename T>
void silu_forward(T* __restrict out, const T* __restrict x, int64_t n) {
  parallel_for(n, 8, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) out[i] = x[i] * stable_sigmoid(x[i]);
  });
}

template <typename T>
void silu_backward(T* __restrict dx, const T* __restrict dout, const T* __restrict x, int64_t n) {
  parallel_for(n, 8, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) {
      const T s = stable_sigmoid(x[i]);
      dx[i] += dout[i] * s * (T(1) + x[i] * (T(1) - s));
    }
  });
}

template <typename T>
void relu_forward(T* __restrict out, const T* __restrict x, int64_t n) {
  parallel_for(n, 1, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) out[i] = x[i] < T(0) ? T(0) : x[i];  // NaN passes, as torch
  });
}

template <typename T>
void relu_backward(T* __restrict dx, const T* __restrict dout, const T* __restrict y, int64_t n) {
  parallel_for(n, 1, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) dx[i] += y[i] > T(0) ? dout[i] : T(0);
  });
}

// GELU is not on YOLOv8's path (DINOv2's MLP uses it). Float forward uses the
// vectorised gelu_f32 (gelu_f32.h; Phi within ~4 ulp); double, the gradcheck and
// reference path, keeps std::erfc. The backward stays in double for both.
constexpr double kInvSqrt2 = 0.70710678118654752440;
constexpr double kInvSqrt2Pi = 0.39894228040143267794;

inline void gelu_forward_range(float* __restrict out, const float* __restrict x, int64_t lo, int64_t hi) {
  for (int64_t i = lo; i < hi; ++i) out[i] = gelu_f32(x[i]);
}
inline void gelu_forward_range(double* __restrict out, const double* __restrict x, int64_t lo, int64_t hi) {
  // erfc(-x/sqrt2)/2 rather than (1 + erf(x/sqrt2))/2: no cancellation for x << 0.
  for (int64_t i = lo; i < hi; ++i) out[i] = x[i] * 0.5 * std::erfc(-x[i] * kInvSqrt2);
}

template <typename T>
void gelu_forward(T* __restrict out, const T* __restrict x, int64_t n) {
  parallel_for(n, 30, [&](int64_t lo, int64_t hi) { gelu_forward_range(out, x, lo, hi); });
}

template <typename T>
void gelu_backward(T* __restrict dx, const T* __restrict dout, const T* __restrict x, int64_t n) {
  parallel_for(n, 40, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) {
      const double v = x[i];
      const double cdf = 0.5 * std::erfc(-v * kInvSqrt2);
      const double pdf = kInvSqrt2Pi * std::exp(-0.5 * v * v);
      dx[i] += static_cast<T>(static_cast<double>(dout[i]) * (cdf + v * pdf));
    }
  });
}

// ---- autograd glue -----------------------------------------------------------

// One node type for the four activations; the kind picks the kernel pair.
enum class ActKind { sigmoid, silu, relu, gelu };

struct ActivationNode : Node {
  ActKind kind = ActKind::sigmoid;
  Tensor saved;  // x for silu/gelu, detached y for sigmoid/relu

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      T* dx = dinp[0].data<T>();
      const T* g = dout[0].data<T>();
      const T* s = saved.data<T>();
      const int64_t n = dout[0].numel();
      switch (kind) {
        case ActKind::sigmoid: sigmoid_backward<T>(dx, g, s, n); break;
        case ActKind::silu: silu_backward<T>(dx, g, s, n); break;
        case ActKind::relu: relu_backward<T>(dx, g, s, n); break;
        case ActKind::gelu: gelu_backward<T>(dx, g, s, n); break;
      }
    });
  }
  void release_saved() override { saved = Tensor(); }
};

// Contiguous input, forward kernel, then (if a gradient can flow) a node
// holding one alias: y for sigmoid/relu, x for silu/gelu.
Tensor activation(ActKind kind, OpId id, const Tensor& x_in) {
  const char* op = op_name(id);
  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  Tensor out = Tensor::empty(x.shape(), x.dtype());
  dispatch_float(op, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    T* y = out.data<T>();
    const T* px = x.data<T>();
    const int64_t n = x.numel();
    switch (kind) {
      case ActKind::sigmoid: sigmoid_forward<T>(y, px, n); break;
      case ActKind::silu: silu_forward<T>(y, px, n); break;
      case ActKind::relu: relu_forward<T>(y, px, n); break;
      case ActKind::gelu: gelu_forward<T>(y, px, n); break;
    }
  });
  if (needs_grad({&x_in})) {
    auto node = record_node<ActivationNode>(id, {&x_in}, out);
    node->kind = kind;
    const bool keep_output = kind == ActKind::sigmoid || kind == ActKind::relu;
    node->saved = keep_output ? out.detach() : x.detach();
  }
  return out;
}

}  // namespace

Tensor sigmoid(const Tensor& x) { return activation(ActKind::sigmoid, OpId::Sigmoid, x); }
Tensor silu(const Tensor& x) { return activation(ActKind::silu, OpId::Silu, x); }
Tensor relu(const Tensor& x) { return activation(ActKind::relu, OpId::Relu, x); }
Tensor gelu(const Tensor& x) { return activation(ActKind::gelu, OpId::Gelu, x); }

}  // namespace auxft
