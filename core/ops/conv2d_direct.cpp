// conv2d as a direct convolution over "phase planes", instead of im2col +
// blocked GEMM: the forward of every non-1x1 conv, and the input gradient of
// stride-1 convs (a stride-1 conv of dout, see conv2d_backward_input_direct).
//
// Why: im2col writes C*KH*KW values per output pixel and the blocked GEMM
// then packs them again. For the RGB stem (K = 27, OC = 16) those copies
// cost more than the 27*16 FMAs they feed (34-38% of sgemm measured), and on
// every 3x3 YOLOv8n layer and the Translator conv this direct form measured
// 1.2-2x faster (docs/performance.md). Per band of output rows, the input is
// copied once into SW planes per (channel, input row), plane s holding the
// columns (u + qmin)*SW + s, zero outside the image. Every tap (c, kh, kw) of
// an output row is then one contiguous, shifted row of a plane:
//   x[c][oh*SH - PH + kh][ow*SW - PW + kw] = plane(c, t, s)[ow + q - qmin]
//   with kw - PW = q*SW + s (0 <= s < SW), t = oh*SH - PH + kh - (band's first input row)
// and gemm_row_pointers reads those K rows in place, writing each output row
// once with the bias already in its accumulators.
#include "core/ops/conv2d_direct.h"

#include <algorithm>
#include <cstring>

#include "core/kernels/gemm_row_pointers.h"
#include "core/kernels/parallel.h"
#include "core/tensor.h"

namespace auxft {

namespace {

int64_t floor_div(int64_t a, int64_t b) { return a >= 0 ? a / b : -((-a + b - 1) / b); }
int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }

// Wide bands (stride 1): with plane rows exactly OW + KW - 1 long, the band's
// plane rows of one (channel) are contiguous, so output pixel (oh, ow) of the
// band reads its taps at one fixed offset from (oh - oh0)*width + ow: the R
// output rows are one GEMM row of (R - 1)*width + OW columns, KW - 1 of them
// discarded per row, instead of R rows each padded to whole vectors. Chosen
// where that saves >= 10% of the vectors (rows of 21: 2 vectors of 16 for 21
// pixels; 4 rows wide: 6 vectors); each output is summed as in a narrow band.
template <typename T>
bool saves_vectors(int64_t ow, int64_t width) {
  constexpr int64_t kRows = 4, L = gemm_row_pointers_step<T>();
  const int64_t narrow = kRows * ((ow + L - 1) / L), wide = ((kRows - 1) * width + ow + L - 1) / L;
  return 10 * wide <= 9 * narrow;
}

// Where the taps land in the planes (see the file comment).
struct PlaneGeom {
  int64_t qmin, qmax;  // range of q over kw
  int64_t width;       // plane row length: padded(OW) + qmax - qmin (wide: OW + KW - 1)
  int64_t band_rows;   // R: output rows per work item
  int64_t in_rows;     // input rows a band reads: (R - 1)*SH + KH
  bool wide;           // stride 1, a band's rows as one wide row (see saves_vectors)

  template <typename T>
  static PlaneGeom make(const ConvGeom& g) {
    PlaneGeom p{};
    p.qmin = floor_div(-g.PW, g.SW);
    p.qmax = floor_div(g.KW - 1 - g.PW, g.SW);
    p.wide = g.SH == 1 && g.SW == 1 && saves_vectors<T>(g.OW, g.OW + g.KW - 1);
    p.width = p.wide ? g.OW + g.KW - 1 : gemm_row_pointers_padded<T>(g.OW) + p.qmax - p.qmin;
    // Bands of ~128 KiB of planes (they stay in L2 while the band's rows are
    // computed), but at least 4 items per thread for balance at batch 1.
    const int64_t row_bytes = g.C * g.SH * g.SW * p.width * static_cast<int64_t>(sizeof(T));
    p.band_rows = std::clamp<int64_t>(128 * 1024 / std::max<int64_t>(row_bytes, 1), 1, g.OH);
    p.band_rows = std::max<int64_t>(1, std::min(p.band_rows, g.OH / (4 * num_threads())));
    p.in_rows = (p.band_rows - 1) * g.SH + g.KH;
    return p;
  }
};

// planes[(c*in_rows + t)*SW + s][u] for the band starting at input row ih0.
template <typename T>
void build_planes(const T* x, const ConvGeom& g, const PlaneGeom& pg, int64_t ih0, T* planes) {
  for (int64_t c = 0; c < g.C; ++c)
    for (int64_t t = 0; t < pg.in_rows; ++t) {
      T* row = planes + (c * pg.in_rows + t) * g.SW * pg.width;
      const int64_t ih = ih0 + t;
      if (ih < 0 || ih >= g.H) {
        std::fill(row, row + g.SW * pg.width, T(0));
        continue;
      }
      const T* src = x + (c * g.H + ih) * g.W;
      for (int64_t s = 0; s < g.SW; ++s) {
        T* dst = row + s * pg.width;
        // u holds column (u + qmin)*SW + s: inside the image for u in [lo, hi).
        const int64_t lo = std::min(-pg.qmin, pg.width);
        const int64_t hi = s < g.W ? std::clamp((g.W - 1 - s) / g.SW - pg.qmin + 1, lo, pg.width) : lo;
        std::fill(dst, dst + lo, T(0));
        const T* in = src + s;  // column (lo + qmin)*SW + s = s
        T* d = dst + lo;
        const int64_t n = hi - lo;
        if (g.SW == 1) {
          std::memcpy(d, in, static_cast<size_t>(n) * sizeof(T));
        } else if (g.SW == 2) {
          for (int64_t i = 0; i < n; ++i) d[i] = in[2 * i];  // compile-time stride: vectorises
        } else {
          for (int64_t i = 0; i < n; ++i) d[i] = in[i * g.SW];
        }
        std::fill(dst + hi, dst + pg.width, T(0));
      }
    }
}

// Output rows [oh0, oh1) of one image (out: OC x P) from a wide band's planes:
// one GEMM row of (R - 1)*width + OW columns into a scratch block, whose
// rows are then copied out without the KW - 1 discarded columns (accumulate:
// out's values are copied in first, so each output is still C + the blocks).
template <typename T>
void wide_band(T* out, const T* w, const T* b, int64_t OC, const ConvGeom& g, const PlaneGeom& pg, const T* planes,
               int64_t oh0, int64_t oh1, const T** rows, bool accumulate) {
  const int64_t R = oh1 - oh0, n = (R - 1) * pg.width + g.OW, P = g.pixels(), K = g.C * g.kernel_area();
  int64_t k = 0;
  for (int64_t c = 0; c < g.C; ++c)
    for (int64_t kh = 0; kh < g.KH; ++kh)
      for (int64_t kw = 0; kw < g.KW; ++kw, ++k) rows[k] = planes + (c * pg.in_rows + kh) * pg.width + kw;
  T* wide = thread_workspace<T>(2, static_cast<size_t>(OC * n));
  const size_t row_bytes = sizeof(T) * static_cast<size_t>(g.OW);
  if (accumulate)
    for (int64_t o = 0; o < OC; ++o)
      for (int64_t r = 0; r < R; ++r) {
        T* dst = wide + o * n + r * pg.width;
        std::memcpy(dst, out + o * P + (oh0 + r) * g.OW, row_bytes);
        if (r + 1 < R) std::fill(dst + g.OW, dst + pg.width, T(0));  // discarded columns: defined values
      }
  gemm_row_pointers<T>(OC, n, K, w, K, rows, b, wide, n, accumulate);
  for (int64_t o = 0; o < OC; ++o)
    for (int64_t r = 0; r < R; ++r) std::memcpy(out + o * P + (oh0 + r) * g.OW, wide + o * n + r * pg.width, row_bytes);
}

// out = conv(x, w) + b, or out += that (accumulate).
template <typename T>
void direct_conv(T* out, const T* x, const T* w, const T* b, int64_t N, int64_t OC, const ConvGeom& g,
                 bool accumulate) {
  const int64_t P = g.pixels(), K = g.C * g.kernel_area();
  const PlaneGeom pg = PlaneGeom::make<T>(g);
  const int64_t bands = ceil_div(g.OH, pg.band_rows);
  const size_t plane_elems = static_cast<size_t>(g.C * pg.in_rows * g.SW * pg.width);
  // A wide band's last vector runs up to one vector past the last plane row.
  const size_t tail = pg.wide ? static_cast<size_t>(gemm_row_pointers_step<T>()) : 0;
  parallel_items(N * bands, OC * K * pg.band_rows * g.OW, [&](int64_t item) {
    const int64_t n = item / bands, oh0 = (item % bands) * pg.band_rows;
    const int64_t oh1 = std::min(g.OH, oh0 + pg.band_rows);
    T* planes = thread_workspace<T>(0, plane_elems + tail);
    build_planes(x + n * g.C * g.H * g.W, g, pg, oh0 * g.SH - g.PH, planes);
    std::fill(planes + plane_elems, planes + plane_elems + tail, T(0));
    const T** rows = static_cast<const T**>(thread_workspace_bytes(1, sizeof(T*) * static_cast<size_t>(K)));
    T* on = out + n * OC * P;
    if (pg.wide) return wide_band(on, w, b, OC, g, pg, planes, oh0, oh1, rows, accumulate);
    for (int64_t oh = oh0; oh < oh1; ++oh) {
      int64_t k = 0;
      for (int64_t c = 0; c < g.C; ++c)
        for (int64_t kh = 0; kh < g.KH; ++kh) {
          const int64_t t = (oh - oh0) * g.SH + kh;
          for (int64_t kw = 0; kw < g.KW; ++kw, ++k) {
            const int64_t q = floor_div(kw - g.PW, g.SW), s = kw - g.PW - q * g.SW;
            rows[k] = planes + ((c * pg.in_rows + t) * g.SW + s) * pg.width + (q - pg.qmin);
          }
        }
      gemm_row_pointers<T>(OC, g.OW, K, w, K, rows, b, on + oh * g.OW, P, accumulate);
    }
  });
}

}  // namespace

template <typename T>
void conv2d_forward_direct(T* out, const T* x, const T* w, const T* b, int64_t N, int64_t OC, const ConvGeom& g) {
  direct_conv(out, x, w, b, N, OC, g, /*accumulate=*/false);
}

bool conv2d_input_grad_is_direct(const ConvGeom& g) {
  return g.SH == 1 && g.SW == 1 && g.PH <= g.KH - 1 && g.PW <= g.KW - 1 && g.kernel_area() > 1;
}

// Stride 1: dx[c][ih][iw] = sum_{o,kh,kw} dout[o][ih + PH - kh][iw + PW - kw] w[o][c][kh][kw]
// (dout = 0 outside OH x OW) is the stride-1 conv of dout with the weights
// flipped in both taps and transposed in channels, w'[c][o][kh'][kw'] =
// w[o][c][KH-1-kh'][KW-1-kw'], and padding KH-1-PH, KW-1-PW: its output is
// H x W again.
template <typename T>
void conv2d_backward_input_direct(T* dx, const T* dout, const T* w, int64_t N, int64_t OC, const ConvGeom& g) {
  const int64_t KK = g.kernel_area();
  Tensor flipped = Tensor::empty({g.C, OC * KK}, DTypeOf<T>::value);  // from the allocator cache
  T* wf = flipped.data<T>();
  for (int64_t o = 0; o < OC; ++o)
    for (int64_t c = 0; c < g.C; ++c)
      for (int64_t kh = 0; kh < g.KH; ++kh)
        for (int64_t kw = 0; kw < g.KW; ++kw)
          wf[(c * OC + o) * KK + (g.KH - 1 - kh) * g.KW + (g.KW - 1 - kw)] = w[((o * g.C + c) * g.KH + kh) * g.KW + kw];
  const ConvGeom t{OC, g.OH, g.OW, g.KH, g.KW, 1, 1, g.KH - 1 - g.PH, g.KW - 1 - g.PW, g.H, g.W};
  direct_conv(dx, dout, wf, static_cast<const T*>(nullptr), N, g.C, t, /*accumulate=*/true);
}

template void conv2d_forward_direct<float>(float*, const float*, const float*, const float*, int64_t, int64_t,
                                           const ConvGeom&);
template void conv2d_forward_direct<double>(double*, const double*, const double*, const double*, int64_t, int64_t,
                                            const ConvGeom&);
template void conv2d_backward_input_direct<float>(float*, const float*, const float*, int64_t, int64_t,
                                                  const ConvGeom&);
template void conv2d_backward_input_direct<double>(double*, const double*, const double*, int64_t, int64_t,
                                                   const ConvGeom&);

}  // namespace auxft
