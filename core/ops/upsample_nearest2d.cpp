// upsample_nearest2d: integer-scale nearest-neighbour upsampling, NCHW
// (YOLOv8's nn.Upsample(scale_factor=2, mode="nearest")).
//
//   out[n,c,oh,ow] = x[n,c,oh/s,ow/s]        (integer division)
// VJP (ADDED into dx, R2):
//   x: dx[n,c,ih,iw] += sum_{a,b in [0,s)} dout[n,c,ih*s+a,iw*s+b]
// Saves: nothing but the shapes.
// Shapes: x (N,C,H,W) -> (N,C,H*s,W*s), s >= 1.
// Planes (n, c) are independent: parallel over planes; each dx entry sums
// its s*s block in a fixed order.
#include <algorithm>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"

namespace auxft {

namespace {

// x (planes, H, W) -> out (planes, H*s, W*s). Each input row is widened
// once into the first of its s output rows, which is then copied s-1 times
// (memcpy-speed; this op is bound by writing s^2 times its input).
template <typename T>
void upsample_nearest2d_forward(T* out, const T* x, int64_t planes, int64_t H, int64_t W, int64_t s) {
  const int64_t OW = W * s;
  parallel_for(planes, H * W * s * s, [&](int64_t lo, int64_t hi) {
    for (int64_t p = lo; p < hi; ++p) {
      const T* xp = x + p * H * W;
      T* op = out + p * H * W * s * s;
      for (int64_t ih = 0; ih < H; ++ih) {
        T* first = op + ih * s * OW;  // output row ih*s, then s-1 copies of it
        for (int64_t iw = 0; iw < W; ++iw) std::fill(first + iw * s, first + (iw + 1) * s, xp[ih * W + iw]);
        for (int64_t a = 1; a < s; ++a) std::copy(first, first + OW, first + a * OW);
      }
    }
  });
}

// dx (planes, H, W) += block sums of dout (planes, H*s, W*s). Each dx
// entry sums its s x s block row by row, then adds once into dx (which
// already holds other consumers' contributions).
template <typename T>
void upsample_nearest2d_backward(T* dx, const T* dout, int64_t planes, int64_t H, int64_t W, int64_t s) {
  const int64_t OW = W * s;
  parallel_for(planes, H * W * s * s, [&](int64_t lo, int64_t hi) {
    for (int64_t p = lo; p < hi; ++p) {
      T* dp = dx + p * H * W;
      const T* gp = dout + p * H * W * s * s;
      for (int64_t ih = 0; ih < H; ++ih)
        for (int64_t iw = 0; iw < W; ++iw) {
          T acc = T(0);
          for (int64_t a = 0; a < s; ++a) {
            const T* g = gp + (ih * s + a) * OW + iw * s;
            for (int64_t b = 0; b < s; ++b) acc += g[b];
          }
          dp[ih * W + iw] += acc;
        }
    }
  });
}

// Nothing saved but the geometry: the VJP does not depend on x.
struct UpsampleNearest2dNode : Node {
  int64_t planes = 0, H = 0, W = 0, s = 1;

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      upsample_nearest2d_backward<T>(dinp[0].data<T>(), dout[0].data<T>(), planes, H, W, s);
    });
  }
};

}  // namespace

Tensor upsample_nearest2d(const Tensor& x_in, int64_t scale) {
  const char* op = "upsample_nearest2d";
  if (!x_in.defined()) shape_error(op, "input must be defined");
  if (x_in.dim() != 4)
    shape_error(op, "expected input (N,C,H,W); got " + shape_str(x_in.shape()));
  if (scale < 1)
    shape_error(op, "scale must be >= 1; got " + std::to_string(scale) + " for input " + shape_str(x_in.shape()));
  const int64_t N = x_in.size(0), C = x_in.size(1), H = x_in.size(2), W = x_in.size(3);
  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  Tensor out = Tensor::empty({N, C, H * scale, W * scale}, x.dtype());
  dispatch_float(op, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    upsample_nearest2d_forward<T>(out.data<T>(), x.data<T>(), N * C, H, W, scale);
  });
  if (needs_grad({&x_in})) {
    auto node = record_node<UpsampleNearest2dNode>(OpId::UpsampleNearest2d, {&x_in}, out);
    node->planes = N * C;
    node->H = H;
    node->W = W;
    node->s = scale;
  }
  return out;
}

}  // namespace auxft
