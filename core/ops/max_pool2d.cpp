// max_pool2d: NCHW max pooling, padding = -inf, floor output size (as torch).
//
//   out[n,c,oh,ow] = max_{kh,kw} x[n,c,oh*SH-PH+kh,ow*SW-PW+kw]   (in-image taps only)
//   idx[n,c,oh,ow] = flat in-plane index ih*W+iw of the winning tap: the
//                    first maximum in row-major window order; a NaN wins and
//                    the last NaN is kept (torch's `val > max || isnan(val)`)
// VJP (ADDED into dx, R2):
//   x: dx[n,c,idx[n,c,oh,ow]] += dout[n,c,oh,ow]
// Saves: idx (i64, out's shape) and x's shape; not x itself.
// Shapes: x (N,C,H,W) -> (N,C,OH,OW), OH = (H + 2 PH - KH) / SH + 1;
//   padding must be <= kernel / 2 (as torch), so every window has a tap.
//
// The max over a KH x KW window is computed separably: a horizontal max over
// KW taps per input row (with the winning column), then a vertical max over
// KH of those row results. The first row holding the window maximum, and in
// it the first column, is exactly the first maximum in row-major order, so
// the tie rule (and the NaN rule) is unchanged; the cost drops from KH*KW to
// KH+KW compares per output, which is what SPPF's three k5 s1 p2 pools need.
// Planes (n, c) are independent: parallel over planes, no atomics.
#include <algorithm>
#include <cmath>
#include <limits>

#include "core/autograd/tape.h"
#include "core/kernels/im2col.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"

namespace auxft {

namespace {

struct PoolGeom {
  int64_t H, W, KH, KW, SH, SW, PH, PW, OH, OW;
};

// v replaces the running max m (torch's rule, see above).
template <typename T>
inline bool takes_over(T v, T m) {
  return v > m || v != v;
}

// One plane: out (OH, OW) and, when idx is not null, the winners' indices.
// hmax / harg: scratch of H * OW (the horizontal pass over every input row).
template <typename T>
void max_pool_plane(const T* x, T* out, int64_t* idx, const PoolGeom& g, T* hmax, int32_t* harg) {
  const T ninf = -std::numeric_limits<T>::infinity();
  // Horizontal pass: hmax[ih][ow] = max over the in-image taps of row ih.
  for (int64_t ow = 0; ow < g.OW; ++ow) {
    const int64_t iw0 = ow * g.SW - g.PW;
    const int64_t lo = std::max<int64_t>(iw0, 0), hi = std::min<int64_t>(iw0 + g.KW, g.W);
    // Interior columns (all KW taps inside) are handled in the vector loop below.
    if (lo == iw0 && hi == iw0 + g.KW) continue;
    for (int64_t ih = 0; ih < g.H; ++ih) {
      const T* row = x + ih * g.W;
      T m = ninf;
      int32_t a = static_cast<int32_t>(lo);
      for (int64_t iw = lo; iw < hi; ++iw)
        if (takes_over(row[iw], m)) {
          m = row[iw];
          a = static_cast<int32_t>(iw);
        }
      hmax[ih * g.OW + ow] = m;
      harg[ih * g.OW + ow] = a;
    }
  }
  // Interior: ow in [ow_a, ow_b), vectorisable over ow.
  const int64_t ow_a = std::min<int64_t>(g.OW, (g.PW + g.SW - 1) / g.SW);
  const int64_t ow_b = std::max<int64_t>(ow_a, std::min<int64_t>(g.OW, g.W + g.PW - g.KW >= 0 ? (g.W + g.PW - g.KW) / g.SW + 1 : 0));
  for (int64_t ih = 0; ih < g.H && ow_b > ow_a; ++ih) {
    const T* row = x + ih * g.W;  // taps ow*SW - PW + kw are all in the row here
    T* hm = hmax + ih * g.OW;
    int32_t* ha = harg + ih * g.OW;
    for (int64_t ow = ow_a; ow < ow_b; ++ow) {
      hm[ow] = row[ow * g.SW - g.PW];
      ha[ow] = static_cast<int32_t>(ow * g.SW - g.PW);
    }
    for (int64_t kw = 1; kw < g.KW; ++kw)
      for (int64_t ow = ow_a; ow < ow_b; ++ow) {
        const T v = row[ow * g.SW - g.PW + kw];
        const bool t = takes_over(v, hm[ow]);
        hm[ow] = t ? v : hm[ow];
        ha[ow] = t ? static_cast<int32_t>(ow * g.SW - g.PW + kw) : ha[ow];
      }
  }
  // Vertical pass over the row results.
  for (int64_t oh = 0; oh < g.OH; ++oh) {
    const int64_t ih0 = oh * g.SH - g.PH;
    const int64_t lo = std::max<int64_t>(ih0, 0), hi = std::min<int64_t>(ih0 + g.KH, g.H);
    T* o = out + oh * g.OW;
    int64_t* oi = idx ? idx + oh * g.OW : nullptr;
    std::copy(hmax + lo * g.OW, hmax + (lo + 1) * g.OW, o);
    if (oi)
      for (int64_t ow = 0; ow < g.OW; ++ow) oi[ow] = lo * g.W + harg[lo * g.OW + ow];
    for (int64_t ih = lo + 1; ih < hi; ++ih) {
      const T* hm = hmax + ih * g.OW;
      if (oi) {
        const int32_t* ha = harg + ih * g.OW;
        for (int64_t ow = 0; ow < g.OW; ++ow)
          if (takes_over(hm[ow], o[ow])) {
            o[ow] = hm[ow];
            oi[ow] = ih * g.W + ha[ow];
          }
      } else {
        for (int64_t ow = 0; ow < g.OW; ++ow) o[ow] = takes_over(hm[ow], o[ow]) ? hm[ow] : o[ow];
      }
    }
  }
}

// x (planes, H, W) -> out (planes, OH, OW), idx likewise (or null).
template <typename T>
void max_pool2d_forward(T* out, int64_t* idx, const T* x, int64_t planes, const PoolGeom& g) {
  parallel_for(planes, g.H * g.OW * 2 + g.OH * g.OW * g.KH, [&](int64_t lo, int64_t hi) {
    T* hmax = thread_workspace<T>(2, static_cast<size_t>(g.H * g.OW));
    int32_t* harg = thread_workspace<int32_t>(3, static_cast<size_t>(g.H * g.OW));
    for (int64_t p = lo; p < hi; ++p)
      max_pool_plane(x + p * g.H * g.W, out + p * g.OH * g.OW, idx ? idx + p * g.OH * g.OW : nullptr, g,
                     hmax, harg);
  });
}

// dx (planes, H, W) += scatter of dout (planes, OH, OW) through idx.
template <typename T>
void max_pool2d_backward(T* dx, const T* dout, const int64_t* idx, int64_t planes, const PoolGeom& g) {
  const int64_t O = g.OH * g.OW, HW = g.H * g.W;
  parallel_for(planes, O, [&](int64_t lo, int64_t hi) {
    for (int64_t p = lo; p < hi; ++p) {
      T* d = dx + p * HW;
      const T* g_out = dout + p * O;
      const int64_t* ix = idx + p * O;
      for (int64_t i = 0; i < O; ++i) d[ix[i]] += g_out[i];
    }
  });
}

struct MaxPool2dNode : Node {
  Tensor idx;  // i64, out's shape
  PoolGeom g{};
  int64_t planes = 0;

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      max_pool2d_backward<T>(dinp[0].data<T>(), dout[0].data<T>(), idx.data<int64_t>(), planes, g);
    });
  }
  void release_saved() override { idx = Tensor(); }
};

}  // namespace

Tensor max_pool2d(const Tensor& x_in, const Pool2dParams& p) {
  const char* op = "max_pool2d";
  if (!x_in.defined()) shape_error(op, "input must be defined");
  const auto [KH, KW] = p.kernel;
  const auto [SH, SW] = p.stride;
  const auto [PH, PW] = p.padding;
  const std::string desc = "input " + shape_str(x_in.shape()) + ", kernel [" + std::to_string(KH) + ", " +
                           std::to_string(KW) + "], stride [" + std::to_string(SH) + ", " +
                           std::to_string(SW) + "], padding [" + std::to_string(PH) + ", " +
                           std::to_string(PW) + "]";
  if (x_in.dim() != 4) shape_error(op, "expected input (N,C,H,W); got " + desc);
  if (KH < 1 || KW < 1 || SH < 1 || SW < 1 || PH < 0 || PW < 0)
    shape_error(op, "kernel and stride must be >= 1, padding >= 0; got " + desc);
  if (2 * PH > KH || 2 * PW > KW) shape_error(op, "padding must be at most half the kernel; got " + desc);
  const int64_t N = x_in.size(0), C = x_in.size(1), H = x_in.size(2), W = x_in.size(3);
  if (H + 2 * PH < KH || W + 2 * PW < KW) shape_error(op, "kernel larger than the padded input: " + desc);
  PoolGeom g{H, W, KH, KW, SH, SW, PH, PW, (H + 2 * PH - KH) / SH + 1, (W + 2 * PW - KW) / SW + 1};

  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  Tensor out = Tensor::empty({N, C, g.OH, g.OW}, x.dtype());
  const bool grad = needs_grad({&x_in});
  Tensor idx = grad ? Tensor::empty({N, C, g.OH, g.OW}, DType::i64) : Tensor();
  dispatch_float(op, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    max_pool2d_forward<T>(out.data<T>(), grad ? idx.data<int64_t>() : nullptr, x.data<T>(), N * C, g);
  });
  if (grad) {
    auto node = record_node<MaxPool2dNode>(OpId::MaxPool2d, {&x_in}, out);
    node->idx = idx;
    node->g = g;
    node->planes = N * C;
  }
  return out;
}

}  // namespace auxft
