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
// Stride-1 pools (SPPF) run both passes over the whole plane as flat arrays
// (long vector loops); strided ones row by row. On [16,128,21,21] k5 s1 p2
// at 1 thread: 3.2 ns per output with indices (1.6 without) against 11.5 ns
// for a direct 25-tap loop.
// Planes (n, c) are independent: parallel over planes, no atomics; the
// backward scatter of a plane is sequential, so overlapping windows that
// share a winner add up in a fixed order.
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

// One plane: out (OH, OW) and, with kIdx, the winners' flat indices.
// Scratch (per thread): hmax / harg of H * OW (the horizontal pass over every
// input row: row max and its flat index ih * W + iw), prow of W + 2 PW (one
// input row between -inf pads), vbuf of OW.
// Every loop is branch-free over ow, so it vectorises (compare, blend value
// and index); a data-dependent `if` here mispredicts on half the taps.
// The geometry is copied into locals: with stores through int pointers in
// the loops, the compiler would otherwise reload it from memory each time.
template <typename T, bool kIdx>
void max_pool_plane(const T* x, T* out, int64_t* idx, const PoolGeom& g, T* hmax, int32_t* harg, T* prow,
                    int32_t* vbuf) {
  const int64_t H = g.H, W = g.W, KH = g.KH, KW = g.KW, SH = g.SH, SW = g.SW, PH = g.PH, PW = g.PW;
  const int64_t OH = g.OH, OW = g.OW;
  const T ninf = -std::numeric_limits<T>::infinity();
  std::fill(prow, prow + PW, ninf);
  std::fill(prow + PW + W, prow + 2 * PW + W, ninf);
  // Horizontal pass. Each window starts from its first in-image tap
  // (column max(ow*SW - PW, 0), which exists as PW <= KW/2): an all -inf
  // window then reports that tap, as torch does. Pads are -inf and never
  // take over (-inf > m is false, and they are not NaN).
  for (int64_t ih = 0; ih < H; ++ih) {
    std::copy(x + ih * W, x + (ih + 1) * W, prow + PW);
    T* hm = hmax + ih * OW;
    int32_t* ha = harg + ih * OW;
    const int32_t base = static_cast<int32_t>(ih * W);
    for (int64_t ow = 0; ow < OW; ++ow) {
      const int64_t first = std::max<int64_t>(ow * SW - PW, 0);
      hm[ow] = prow[first + PW];
      if (kIdx) ha[ow] = base + static_cast<int32_t>(first);
    }
    for (int64_t kw = 0; kw < KW; ++kw)
      for (int64_t ow = 0; ow < OW; ++ow) {
        const T v = prow[ow * SW + kw];  // x[ih][ow*SW - PW + kw]
        const bool t = takes_over(v, hm[ow]);
        hm[ow] = t ? v : hm[ow];
        if (kIdx) ha[ow] = t ? base + static_cast<int32_t>(ow * SW + kw - PW) : ha[ow];
      }
  }
// Vertical pass over the row results, branch-free as well.
  for (int64_t oh = 0; oh < OH; ++oh) {
    const int64_t ih0 = oh * SH - PH;
    const int64_t lo = std::max<int64_t>(ih0, 0), hi = std::min<int64_t>(ih0 + KH, H);
    T* o = out + oh * OW;
    std::copy(hmax + lo * OW, hmax + (lo + 1) * OW, o);
    if (kIdx) std::copy(harg + lo * OW, harg + (lo + 1) * OW, vbuf);
    for (int64_t ih = lo + 1; ih < hi; ++ih) {
      const T* hm = hmax + ih * OW;
      const int32_t* ha = harg + ih * OW;
      for (int64_t ow = 0; ow < OW; ++ow) {
        const bool t = takes_over(hm[ow], o[ow]);
        o[ow] = t ? hm[ow] : o[ow];
        if (kIdx) vbuf[ow] = t ? ha[ow] : vbuf[ow];
      }
    }
    if (kIdx)
      for (int64_t ow = 0; ow < OW; ++ow) idx[oh * OW + ow] = vbuf[ow];
  }
}

// Stride 1 in both dims (SPPF's k5 s1 p2): the same two passes, but over
// the whole plane as flat arrays with row pitch Wp = W + 2 PW, so that each
// pass is one long vector loop instead of H loops of OW (for a 21-wide SPPF
// plane the scalar remainder of every short loop cost more than its body).
// Entries in the pitch columns c >= OW mix neighbouring rows and are never
// read back. Winners are kept as the tap offsets kw / kh, initialised to
// the first in-image tap (the winner of an all -inf window, as in torch);
// -inf pads never take over.
// Scratch: tbuf H*Wp + KW + Hp*Wp + OH*Wp of T, ibuf (H + OH)*Wp of int32.
template <typename T, bool kIdx>
void max_pool_plane_s1(const T* x, T* out, int64_t* idx, const PoolGeom& g, T* tbuf, int32_t* ibuf) {
  const int64_t H = g.H, W = g.W, KH = g.KH, KW = g.KW, PH = g.PH, PW = g.PW, OH = g.OH, OW = g.OW;
  const int64_t Wp = W + 2 * PW, Hp = H + 2 * PH;
  const T ninf = -std::numeric_limits<T>::infinity();
  T* pin = tbuf;                // H rows of x between -inf pads, then KW -inf
  T* hm = pin + H * Wp + KW;    // Hp rows: PH -inf rows, H rows of row maxima, PH -inf rows
  T* vm = hm + Hp * Wp;         // OH rows of window maxima
  int32_t* hk = ibuf;           // winning kw per row-max entry
  int32_t* vk = hk + H * Wp;    // winning kh per window entry
  for (int64_t ih = 0; ih < H; ++ih) {
    T* r = pin + ih * Wp;
    std::fill(r, r + PW, ninf);
    std::copy(x + ih * W, x + (ih + 1) * W, r + PW);
    std::fill(r + PW + W, r + Wp, ninf);
  }
  std::fill(pin + H * Wp, pin + H * Wp + KW, ninf);
  // Horizontal: hrow[j] = max_kw pin[j + kw], j = ih * Wp + ow.
  T* hrow = hm + PH * Wp;
  const int64_t n1 = H * Wp;
  std::fill(hm, hm + Hp * Wp, ninf);
  if (kIdx)
    for (int64_t ih = 0; ih < H; ++ih)
      for (int64_t c = 0; c < Wp; ++c) hk[ih * Wp + c] = static_cast<int32_t>(std::max<int64_t>(PW - c, 0));
  for (int64_t kw = 0; kw < KW; ++kw)
    for (int64_t j = 0; j < n1; ++j) {
      const T v = pin[j + kw];
      const bool t = takes_over(v, hrow[j]);
      hrow[j] = t ? v : hrow[j];
      if (kIdx) hk[j] = t ? static_cast<int32_t>(kw) : hk[j];
    }
  // Vertical: vm[j] = max_kh hm[j + kh * Wp], j = oh * Wp + ow.
  const int64_t n2 = OH * Wp;
  std::fill(vm, vm + n2, ninf);
  if (kIdx)
    for (int64_t oh = 0; oh < OH; ++oh)
      std::fill(vk + oh * Wp, vk + (oh + 1) * Wp, static_cast<int32_t>(std::max<int64_t>(PH - oh, 0)));
  for (int64_t kh = 0; kh < KH; ++kh) {
    const T* src = hm + kh * Wp;
    for (int64_t j = 0; j < n2; ++j) {
      const T v = src[j];
      const bool t = takes_over(v, vm[j]);
      vm[j] = t ? v : vm[j];
      if (kIdx) vk[j] = t ? static_cast<int32_t>(kh) : vk[j];
    }
  }
  for (int64_t oh = 0; oh < OH; ++oh) {
    std::copy(vm + oh * Wp, vm + oh * Wp + OW, out + oh * OW);
    if (kIdx)
      for (int64_t ow = 0; ow < OW; ++ow) {
        const int64_t ih = oh - PH + vk[oh * Wp + ow];
        idx[oh * OW + ow] = ih * W + ow - PW + hk[ih * Wp + ow];
      }
  }
}

// x (planes, H, W) -> out (planes, OH, OW), idx likewise (or null: the
// forward without grad skips the index bookkeeping).
template <typename T>
void max_pool2d_forward(T* out, int64_t* idx, const T* x, int64_t planes, const PoolGeom& g) {
  const bool s1 = g.SH == 1 && g.SW == 1;
  const int64_t Wp = g.W + 2 * g.PW, Hp = g.H + 2 * g.PH;
  const size_t tn = s1 ? static_cast<size_t>((g.H + Hp + g.OH) * Wp + g.KW)
                       : static_cast<size_t>(g.H * g.OW + g.W + 2 * g.PW);
  const size_t in = s1 ? static_cast<size_t>((g.H + g.OH) * Wp) : static_cast<size_t>(g.H * g.OW + g.OW);
  parallel_for(planes, g.H * g.OW * g.KW + g.OH * g.OW * g.KH, [&](int64_t lo, int64_t hi) {
    T* tbuf = thread_workspace<T>(2, tn);
    int32_t* ibuf = thread_workspace<int32_t>(3, in);
    for (int64_t p = lo; p < hi; ++p) {
      const T* xp = x + p * g.H * g.W;
      T* op = out + p * g.OH * g.OW;
      int64_t* ip = idx ? idx + p * g.OH * g.OW : nullptr;
      if (s1) {
        if (idx) max_pool_plane_s1<T, true>(xp, op, ip, g, tbuf, ibuf);
        else max_pool_plane_s1<T, false>(xp, op, ip, g, tbuf, ibuf);
      } else {
        T* prow = tbuf + g.H * g.OW;
        int32_t* vbuf = ibuf + g.H * g.OW;
        if (idx) max_pool_plane<T, true>(xp, op, ip, g, tbuf, ibuf, prow, vbuf);
        else max_pool_plane<T, false>(xp, op, ip, g, tbuf, ibuf, prow, vbuf);
      }
    }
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
  // Not structured bindings: clang < 16 cannot capture those in desc below.
  const auto KH = std::get<0>(p.kernel), KW = std::get<1>(p.kernel);
  const auto SH = std::get<0>(p.stride), SW = std::get<1>(p.stride);
  const auto PH = std::get<0>(p.padding), PW = std::get<1>(p.padding);
  // Built only on the error paths (this op runs thousands of times per step).
  auto desc = [&] {
    return "input " + shape_str(x_in.shape()) + ", kernel [" + std::to_string(KH) + ", " + std::to_string(KW) +
           "], stride [" + std::to_string(SH) + ", " + std::to_string(SW) + "], padding [" + std::to_string(PH) +
           ", " + std::to_string(PW) + "]";
  };
  if (x_in.dim() != 4) shape_error(op, "expected input (N,C,H,W); got " + desc());
  if (KH < 1 || KW < 1 || SH < 1 || SW < 1 || PH < 0 || PW < 0)
    shape_error(op, "kernel and stride must be >= 1, padding >= 0; got " + desc());
  // As torch: with more padding a window could lie entirely in the padding.
  if (2 * PH > KH || 2 * PW > KW) shape_error(op, "padding must be at most half the kernel; got " + desc());
  const int64_t N = x_in.size(0), C = x_in.size(1), H = x_in.size(2), W = x_in.size(3);
  if (H + 2 * PH < KH || W + 2 * PW < KW) shape_error(op, "kernel larger than the padded input: " + desc());
  // The passes keep in-plane indices as int32 (half the scratch traffic).
  if (H * W > std::numeric_limits<int32_t>::max())
    shape_error(op, "planes above 2^31 elements are not supported: " + desc());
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
