// conv2d: 2-D cross-correlation, NCHW, groups = 1, dilation = 1.
//
//   out[n,o,oh,ow] = b[o] + sum_{c,kh,kw} w[o,c,kh,kw] * x[n,c,oh*SH-PH+kh,ow*SW-PW+kw]
//                   (x = 0 outside the image)
// As GEMMs per image n, with col_n = im2col(x_n) of shape (C*KH*KW, OH*OW):
//   out_n = W col_n (+ b),  W viewed as (OC, C*KH*KW)
// VJPs (each ADDED into the incoming gradient buffer, R2):
//   x: dx_n += col2im(W^T dout_n)
//   w: dW   += sum_n dout_n col_n^T
//   b: db   += sum_{n,oh,ow} dout_n
// Saves: x (contiguous alias, if w needs grad), w (if x needs grad); col is recomputed in
// backward rather than kept (9x the input for a 3x3 kernel).
// Shapes: x (N,C,H,W), w (OC,C,KH,KW), b (OC) or undefined, out (N,OC,OH,OW),
//   OH = (H + 2 PH - KH) / SH + 1, OW = (W + 2 PW - KW) / SW + 1.
//
// Forward: 1x1 stride-1 pad-0 convs are one GEMM per tile of pixels (the
// image is its own column matrix); every other conv runs as a direct
// convolution over shifted input rows (conv2d_direct.cpp), measured faster
// than im2col + GEMM on all YOLOv8n shapes (docs/performance.md).
// Parallelisation (measured, see docs/performance.md): backward work items
// own disjoint slices of the gradient (channel blocks of dW, (image, channel
// block) of dx), each im2col tile living in a per-thread workspace sized to
// stay in L2 right before the serial GEMM that consumes it, so every
// reduction has a fixed order: results are bitwise reproducible. 1x1
// stride-1 pad-0 convs skip im2col there too.
#include <algorithm>
#include <type_traits>

#include "core/autograd/tape.h"
#include "core/kernels/gemm.h"
#include "core/kernels/im2col.h"
#include "core/kernels/parallel.h"
#include "core/ops/conv2d_direct.h"
#include "core/ops/ops.h"

namespace auxft {

namespace {

bool is_pointwise(const ConvGeom& g) {
  return g.KH == 1 && g.KW == 1 && g.SH == 1 && g.SW == 1 && g.PH == 0 && g.PW == 0;
}

// Pixels per tile for a column block of `rows` rows: the tile (rows x L
// elements of T) should fit in about half of a Zen 5 core's 1 MiB L2, and L
// a multiple of 16 (one AVX-512 float vector) unless it covers all pixels.
template <typename T>
int64_t tile_pixels(int64_t rows, int64_t pixels) {
  constexpr int64_t kTileBytes = 384 * 1024;  // 128 KiB..1 MiB measured within ~3%
  int64_t L = kTileBytes / (std::max<int64_t>(rows, 1) * static_cast<int64_t>(sizeof(T)));
  L = std::max<int64_t>(L / 16 * 16, 64);
  return std::min(L, pixels);
}

int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }

// ---- forward ------------------------------------------------------------------

// x (N,C,H,W), w (OC, C*KH*KW), b (OC) or null, out (N,OC,OH,OW).
// 1x1 stride-1 pad-0 convs: item (n, tile [p0, p1)) computes
// out_n[:, p0:p1] = W x_n[:, p0:p1] (+ b), the image being its own column
// matrix; the output block is strided (ldc = OH*OW), so no copy-out is
// needed. Every other conv runs direct (conv2d_direct.cpp).
template <typename T>
void conv2d_forward(T* out, const T* x, const T* w, const T* b, int64_t N, int64_t OC,
                    const ConvGeom& g) {
  if (!is_pointwise(g)) return conv2d_forward_direct(out, x, w, b, N, OC, g);
  const int64_t P = g.pixels(), C = g.C;
  int64_t L = tile_pixels<T>(C, P);
  // Enough items to keep every thread busy when the batch is small (a
  // batch-1 512-channel layer at 21x21 has P = 441: 7 tiles of 64 pixels).
  // Tiles shorter than 64 pixels would starve the GEMM kernel (its packed
  // panels are 48 columns wide), so the split stops there.
  const int64_t want = 4 * num_threads();
  // Small images with many channels (21x21, 42x42, >= 256 out channels at
  // batch 1-2): blocks of >= 128 output channels over all pixels instead, as
  // many as the threads (equal items): whole-row GEMMs measured 15-22% faster
  // per FLOP than 64-pixel tiles there (docs/performance.md).
  int64_t oblocks = 1;
  if (N * ceil_div(P, L) < want && P <= 2048) {
    const int64_t blocks = std::min(ceil_div(num_threads(), N), OC / 128);
    if (blocks > 1) {
      oblocks = blocks;
      L = P;
    }
  }
  if (oblocks == 1 && N * ceil_div(P, L) < want) {
    const int64_t per_image = ceil_div(want, N);
    L = std::min({L, P, std::max<int64_t>(64, ceil_div(ceil_div(P, per_image), 16) * 16)});
  }
  const int64_t tiles = ceil_div(P, L), per_image = tiles * oblocks;
  parallel_items(N * per_image, OC * C * L / oblocks, [&](int64_t item) {
    const int64_t n = item / per_image, ob = item % per_image / tiles;
    const int64_t p0 = (item % tiles) * L, p1 = std::min(P, p0 + L), len = p1 - p0;
    const int64_t o0 = OC * ob / oblocks / 16 * 16, o1 = ob + 1 == oblocks ? OC : OC * (ob + 1) / oblocks / 16 * 16;
    T* o = out + (n * OC + o0) * P + p0;
    // Bias: pre-fill the block and accumulate (beta = 1) rather than a
    // second pass over the output.
    if (b)
      for (int64_t oc = o0; oc < o1; ++oc) std::fill(o + (oc - o0) * P, o + (oc - o0) * P + len, b[oc]);
    gemm<T>(false, false, o1 - o0, len, C, T(1), w + o0 * C, C, x + n * C * P + p0, P, b ? T(1) : T(0), o, P);
  });
}

// ---- backward -----------------------------------------------------------------

// db (OC) += sum over n and pixels of dout (N,OC,P). Items own output
// channels; each channel sums image by image in a fixed order.
template <typename T>
void conv2d_backward_bias(T* db, const T* dout, int64_t N, int64_t OC, int64_t P) {
  parallel_for(OC, N * P, [&](int64_t lo, int64_t hi) {
    for (int64_t oc = lo; oc < hi; ++oc) {
      T acc = T(0);
      for (int64_t n = 0; n < N; ++n) {
        const T* d = dout + (n * OC + oc) * P;
        T s = T(0);
        for (int64_t p = 0; p < P; ++p) s += d[p];
        acc += s;
      }
      db[oc] += acc;
    }
  });
}

// Pixels per dW tile: tile_pixels of the tallest channel block of the split
// that two threads get (below), whatever the thread count, so the tiles do
// not move with it. One thread's blocks are then up to twice the L2 target
// (384 KiB), within the 128 KiB..1 MiB measured level.
template <typename T>
int64_t dw_tile_pixels(int64_t C, int64_t KK, int64_t P) {
  const int64_t blocks = std::min(C, std::clamp<int64_t>(C * KK / 128, 2, 8));
  return tile_pixels<T>(ceil_div(C, blocks) * KK, P);
}

// The float kernel for every dW GEMM of a conv, picked from all OC rows (the
// OC split below would otherwise hand a small block to Eigen and the rest to
// ours, and the two round differently).
GemmF32Kernel dw_gemm_kernel(int64_t OC, int64_t K) { return gemm_f32_automatic_kernel(OC, K); }

// gemm<T>, with the float kernel forced (double has only Eigen).
template <typename T>
void gemm_with(GemmF32Kernel kernel, bool ta, bool tb, int64_t M, int64_t N, int64_t K, T alpha, const T* A,
               int64_t lda, const T* B, int64_t ldb, T beta, T* C, int64_t ldc) {
  if constexpr (std::is_same_v<T, float>) gemm_f32_using(kernel, ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
  else gemm<T>(ta, tb, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc);
}

// dW (OC, C*KH*KW) += sum_n dout_n col_n^T. Items are (channel block,
// OC block): each owns a rectangle of dW and walks every (image, tile) in
// order, so the sum over n and pixels has a fixed order. The OC split only
// kicks in when there are fewer channels than threads (a 1-channel input),
// at the price of recomputing that channel block's im2col per OC block.
template <typename T>
void conv2d_backward_weight(T* dw, const T* dout, const T* x, int64_t N, int64_t OC,
                            const ConvGeom& g) {
  const int64_t P = g.pixels(), KK = g.kernel_area(), CKK = g.C * KK, HW = g.H * g.W;
  const bool pointwise = is_pointwise(g);
  const int64_t threads = num_threads();
  // Channel blocks of >= ~128 col rows (GEMM N), between 1 and 4 per thread:
  // more blocks balance better, shorter ones slow the GEMM (measured on the
  // bench shapes: the 3- and 16-channel layers want 1 per thread, the
  // 256-channel and wide 1x1 ones gain ~10% from 4).
  const int64_t cblocks = std::min(g.C, std::clamp<int64_t>(CKK / 128, threads, 4 * threads));
  const int64_t oblocks = std::min(ceil_div(threads, cblocks), std::max<int64_t>(1, OC / 8));
  const int64_t items = cblocks * oblocks;
  // Pixel tiles and the GEMM kernel are fixed by the shapes alone, never by
  // the blocks above (which follow the thread count): every dW element then
  // sums the same tiles, each over the same K blocks, in the same order, so
  // dW is bitwise the same at any thread count.
  const int64_t L = pointwise ? P : dw_tile_pixels<T>(g.C, KK, P);
  const GemmF32Kernel kernel = dw_gemm_kernel(OC, L);
  parallel_items(items, ceil_div(2 * N * P * CKK * OC, items), [&](int64_t item) {
    const int64_t cb = item / oblocks, ob = item % oblocks;
    const int64_t c0 = g.C * cb / cblocks, c1 = g.C * (cb + 1) / cblocks;
    const int64_t o0 = OC * ob / oblocks, o1 = OC * (ob + 1) / oblocks;
    const int64_t rows = (c1 - c0) * KK;
    // 1x1: x_n's channel rows are the col block (K = all pixels at once).
    for (int64_t n = 0; n < N; ++n) {
      const T* xn = x + n * g.C * HW;
      const T* dn = dout + n * OC * P + o0 * P;
      for (int64_t p0 = 0; p0 < P; p0 += L) {
        const int64_t p1 = std::min(P, p0 + L), len = p1 - p0;
        const T* col;
        int64_t ldcol;
        if (pointwise) {
          col = xn + c0 * HW + p0;
          ldcol = P;
        } else {
          T* ws = thread_workspace<T>(0, static_cast<size_t>(rows * len));
          im2col(xn, g, c0, c1, p0, p1, ws, len);
          col = ws;
          ldcol = len;
        }
        // dW[o0:o1, c0*KK : c1*KK] += dout_n[o0:o1, p0:p1] * col^T
        gemm_with<T>(kernel, false, true, o1 - o0, rows, len, T(1), dn + p0, P, col, ldcol, T(1),
                     dw + o0 * CKK + c0 * KK, CKK);
      }
    }
  });
}

// dx (N,C,H,W) += col2im(W^T dout_n). Items are (image, channel block):
// the channels of one image receive contributions only from their own rows
// of W^T dout_n, so items are independent.
template <typename T>
void conv2d_backward_input(T* dx, const T* dout, const T* w, int64_t N, int64_t OC,
                           const ConvGeom& g) {
  const int64_t P = g.pixels(), KK = g.kernel_area(), CKK = g.C * KK, HW = g.H * g.W;
  const bool pointwise = is_pointwise(g);
  // Channel blocks: as large as possible (taller GEMMs) while giving >= 2
  // items per thread; a training batch (N >= 4) gets one item per image.
  const int64_t want = 2 * num_threads();
  const int64_t per_image = std::min(g.C, std::max<int64_t>(1, ceil_div(want, N)));
  const int64_t items = N * per_image;
  parallel_items(items, ceil_div(2 * N * P * CKK * OC, items), [&](int64_t item) {
    const int64_t n = item / per_image, cb = item % per_image;
    const int64_t c0 = g.C * cb / per_image, c1 = g.C * (cb + 1) / per_image;
    const int64_t rows = (c1 - c0) * KK;
    const T* dn = dout + n * OC * P;
    T* dxn = dx + n * g.C * HW;
    if (pointwise) {
      // dx_n[c0:c1, :] += W[:, c0:c1]^T dout_n, straight into dx.
      gemm<T>(true, false, rows, P, OC, T(1), w + c0, CKK, dn, P, T(1), dxn + c0 * HW, HW);
      return;
    }
    // Tiles of dcol stay in L2 between the GEMM that writes them and the
    // col2im that scatters them; the item owns dx_n[c0:c1] entirely, so
    // overlapping windows of neighbouring tiles add up in a fixed order.
    const int64_t L = tile_pixels<T>(rows, P);
    T* dcol = thread_workspace<T>(1, static_cast<size_t>(rows * L));
    for (int64_t p0 = 0; p0 < P; p0 += L) {
      const int64_t p1 = std::min(P, p0 + L), len = p1 - p0;
      // dcol = W[:, c0*KK : c1*KK]^T dout_n[:, p0:p1]
      gemm<T>(true, false, rows, len, OC, T(1), w + c0 * KK, CKK, dn + p0, P, T(0), dcol, len);
      col2im(dcol, g, c0, c1, p0, p1, len, dxn);
    }
  });
}

struct Conv2dNode : Node {
  Tensor x, w;  // contiguous aliases of the inputs (each only if needed)
  ConvGeom g{};
  int64_t N = 0, OC = 0;

  // dinp[i] is undefined for inputs that need no gradient (a frozen weight,
  // the image fed to the stem, an absent bias): those passes are skipped.
  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      const T* d = dout[0].data<T>();
      if (dinp.size() > 2 && dinp[2].defined())
        conv2d_backward_bias<T>(dinp[2].data<T>(), d, N, OC, g.pixels());
      if (dinp[1].defined()) conv2d_backward_weight<T>(dinp[1].data<T>(), d, x.data<T>(), N, OC, g);
      if (dinp[0].defined()) {
        if (conv2d_input_grad_is_direct(g))
          conv2d_backward_input_direct<T>(dinp[0].data<T>(), d, w.data<T>(), N, OC, g);
        else
          conv2d_backward_input<T>(dinp[0].data<T>(), d, w.data<T>(), N, OC, g);
      }
    });
  }
  void release_saved() override {
    x = Tensor();
    w = Tensor();
  }
};

}  // namespace

Tensor conv2d(const Tensor& x_in, const Tensor& w_in, const Tensor& b_in, const Conv2dParams& p) {
  const char* op = "conv2d";
  if (!x_in.defined() || !w_in.defined()) shape_error(op, "input and weight must be defined");
  // Built only on the error paths.
  auto shapes = [&] {
    return "input " + shape_str(x_in.shape()) + ", weight " + shape_str(w_in.shape()) +
           (b_in.defined() ? ", bias " + shape_str(b_in.shape()) : "");
  };
  if (x_in.dim() != 4 || w_in.dim() != 4)
    shape_error(op, "expected input (N,C,H,W) and weight (OC,C,KH,KW); got " + shapes());
  if (x_in.dtype() != w_in.dtype() || (b_in.defined() && b_in.dtype() != x_in.dtype()))
    shape_error(op, std::string("dtype mismatch: input ") + dtype_name(x_in.dtype()) + ", weight " +
                        dtype_name(w_in.dtype()) +
                        (b_in.defined() ? std::string(", bias ") + dtype_name(b_in.dtype()) : ""));
  const int64_t N = x_in.size(0), C = x_in.size(1), H = x_in.size(2), W = x_in.size(3);
  const int64_t OC = w_in.size(0), KH = w_in.size(2), KW = w_in.size(3);
  if (w_in.size(1) != C)
    shape_error(op, "weight expects " + std::to_string(w_in.size(1)) + " input channels; got " + shapes());
  if (b_in.defined() && (b_in.dim() != 1 || b_in.size(0) != OC))
    shape_error(op, "bias must be (" + std::to_string(OC) + "); got " + shapes());
  const auto [SH, SW] = p.stride;
  const auto [PH, PW] = p.padding;
  if (SH < 1 || SW < 1 || PH < 0 || PW < 0)
    shape_error(op, "stride must be >= 1 and padding >= 0; got stride [" + std::to_string(SH) + ", " +
                        std::to_string(SW) + "], padding [" + std::to_string(PH) + ", " +
                        std::to_string(PW) + "] for " + shapes());
  if (KH < 1 || KW < 1 || C < 1 || OC < 1 || H + 2 * PH < KH || W + 2 * PW < KW)
    shape_error(op, "kernel larger than the padded input (or an empty dim): " + shapes() + ", padding [" +
                        std::to_string(PH) + ", " + std::to_string(PW) + "]");
  ConvGeom g{C, H, W, KH, KW, SH, SW, PH, PW, (H + 2 * PH - KH) / SH + 1, (W + 2 * PW - KW) / SW + 1};

  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  const Tensor w = w_in.is_contiguous() ? w_in : w_in.contiguous_copy();
  const Tensor b = !b_in.defined() || b_in.is_contiguous() ? b_in : b_in.contiguous_copy();
  Tensor out = Tensor::empty({N, OC, g.OH, g.OW}, x.dtype());
  dispatch_float(op, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    conv2d_forward<T>(out.data<T>(), x.data<T>(), w.data<T>(), b.defined() ? b.data<T>() : nullptr, N, OC, g);
  });
  if (needs_grad({&x_in, &w_in, &b_in})) {
    auto node = record_node<Conv2dNode>(OpId::Conv2d, {&x_in, &w_in, &b_in}, out);
    // x is needed only for dW, w only for dx.
    if (w_in.requires_grad()) node->x = x.detach();
    if (x_in.requires_grad()) node->w = w.detach();
    node->g = g;
    node->N = N;
    node->OC = OC;
  }
  return out;
}

}  // namespace auxft
