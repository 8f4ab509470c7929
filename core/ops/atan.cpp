// atan(x), elementwise (the aspect term of CIoU).
//
//   atan(x)    x: dx += dout / (1 + x^2)        saves: x
#include <cmath>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

// inp, out (n), contiguous.
template <typename T>
void atan_forward(T* out, const T* inp, int64_t n) {
  parallel_for(n, 8, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) out[i] = std::atan(inp[i]);
  });
}

template <typename T>
void atan_backward(T* dinp, const T* dout, const T* inp, int64_t n) {
  parallel_for(n, 4, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) dinp[i] += dout[i] / (T(1) + inp[i] * inp[i]);
  });
}

struct AtanNode : Node {
  Tensor x;
  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    dispatch_float(name(), x.dtype(), [&](auto tag) {
      using T = decltype(tag);
      atan_backward<T>(dinp[0].data<T>(), dout[0].data<T>(), x.data<T>(), x.numel());
    });
  }
  void release_saved() override { x = Tensor(); }
};

}  // namespace

Tensor atan(const Tensor& x_in) {
  Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  Tensor out = Tensor::empty(x.shape(), x.dtype());
  dispatch_float("atan", x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    atan_forward<T>(out.data<T>(), x.data<T>(), x.numel());
  });
  if (needs_grad({&x_in})) record_node<AtanNode>(OpId::Atan, {&x_in}, out)->x = x.detach();
  return out;
}

}  // namespace auxft
