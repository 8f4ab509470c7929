// im2col / col2im kernels and the per-thread workspace (see im2col.h).
#include "core/kernels/im2col.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <new>

namespace auxft {

namespace {

// Output columns ow whose input column ow*S - P + k lies in [0, W):
// [ow_lo, ow_hi), clamped to [0, OW). Outside it the tap reads padding, so
// each output row splits into zero-fill, copy (or strided gather), zero-fill
// with no per-element bounds test.
inline void valid_range(int64_t k, int64_t S, int64_t P, int64_t W, int64_t OW, int64_t& lo,
                        int64_t& hi) {
  // smallest ow with ow*S >= P - k
  const int64_t need = P - k;
  lo = need <= 0 ? 0 : (need + S - 1) / S;
  // largest ow with ow*S - P + k <= W - 1, plus one
  const int64_t top = W - 1 + P - k;
  hi = top < 0 ? 0 : top / S + 1;
  lo = std::min(lo, OW);
  hi = std::clamp(hi, lo, OW);
}

}  // namespace

// Pointer arithmetic below stays inside the buffers: offsets are formed as
// integers and only in-range entries are addressed.
template <typename T>
void im2col(const T* x, const ConvGeom& g, int64_t c0, int64_t c1, int64_t p0, int64_t p1, T* col,
            int64_t ldcol) {
  const int64_t oh_first = p0 / g.OW, oh_last = (p1 - 1) / g.OW;
  int64_t r = 0;  // row of the block
  for (int64_t c = c0; c < c1; ++c) {
    const T* xc = x + c * g.H * g.W;
    for (int64_t kh = 0; kh < g.KH; ++kh)
      for (int64_t kw = 0; kw < g.KW; ++kw, ++r) {
        int64_t lo, hi;
        valid_range(kw, g.SW, g.PW, g.W, g.OW, lo, hi);
        for (int64_t oh = oh_first; oh <= oh_last; ++oh) {
          // This output row's part of [p0, p1): ow in [ow0, ow1), stored at
          // col[r * ldcol + (oh * OW + ow - p0)].
          const int64_t ow0 = oh == oh_first ? p0 - oh * g.OW : 0;
          const int64_t ow1 = oh == oh_last ? p1 - oh * g.OW : g.OW;
          T* dst = col + r * ldcol + (oh * g.OW + ow0 - p0);  // entry of ow0
          const int64_t n = ow1 - ow0;
          const int64_t ih = oh * g.SH - g.PH + kh;
          const int64_t a = std::max(ow0, lo), b = std::min(ow1, hi);
          if (ih < 0 || ih >= g.H || a >= b) {
            std::fill(dst, dst + n, T(0));
            continue;
          }
          std::fill(dst, dst + (a - ow0), T(0));
          // x[ih][ow*SW - PW + kw] for ow in [a, b): all inside the image.
          const T* src = xc + ih * g.W + (a * g.SW - g.PW + kw);
          T* d = dst + (a - ow0);
          if (g.SW == 1) {
            std::memcpy(d, src, static_cast<size_t>(b - a) * sizeof(T));
          } else if (g.SW == 2) {
            // A compile-time stride vectorises (load two vectors, permute);
            // a runtime one stays scalar, 4-5x slower on the stride-2 convs.
            for (int64_t i = 0; i < b - a; ++i) d[i] = src[2 * i];
          } else {
            const int64_t s = g.SW;
            for (int64_t i = 0; i < b - a; ++i) d[i] = src[i * s];
          }
          std::fill(dst + (b - ow0), dst + n, T(0));
        }
      }
  }
}

// The transpose of im2col, in the same loop order: for each col row (c, kh,
// kw) and output row, add the in-image part back to the tap it came from.
// Entries that read padding are dropped.
template <typename T>
void col2im(const T* col, const ConvGeom& g, int64_t c0, int64_t c1, int64_t p0, int64_t p1,
            int64_t ldcol, T* dx) {
  const int64_t oh_first = p0 / g.OW, oh_last = (p1 - 1) / g.OW;
  int64_t r = 0;
  for (int64_t c = c0; c < c1; ++c) {
    T* dxc = dx + c * g.H * g.W;
    for (int64_t kh = 0; kh < g.KH; ++kh)
      for (int64_t kw = 0; kw < g.KW; ++kw, ++r) {
        int64_t lo, hi;
        valid_range(kw, g.SW, g.PW, g.W, g.OW, lo, hi);
        for (int64_t oh = oh_first; oh <= oh_last; ++oh) {
          const int64_t ih = oh * g.SH - g.PH + kh;
          if (ih < 0 || ih >= g.H) continue;
          const int64_t ow0 = oh == oh_first ? p0 - oh * g.OW : 0;
          const int64_t ow1 = oh == oh_last ? p1 - oh * g.OW : g.OW;
          const int64_t a = std::max(ow0, lo), b = std::min(ow1, hi);
          if (a >= b) continue;
          const T* src = col + r * ldcol + (oh * g.OW + a - p0);
          T* d = dxc + ih * g.W + (a * g.SW - g.PW + kw);
          if (g.SW == 1) {
            for (int64_t i = 0; i < b - a; ++i) d[i] += src[i];
          } else if (g.SW == 2) {
            for (int64_t i = 0; i < b - a; ++i) d[2 * i] += src[i];
          } else {
            const int64_t s = g.SW;
            for (int64_t i = 0; i < b - a; ++i) d[i * s] += src[i];
          }
        }
      }
  }
}

// ---- per-thread workspace ----------------------------------------------------

namespace {

struct WorkspaceSlots {
  static constexpr int kSlots = 4;
  void* ptr[kSlots] = {};
  size_t bytes[kSlots] = {};
  ~WorkspaceSlots() {
    for (void* p : ptr) std::free(p);
  }
};

}  // namespace

// thread_local: OpenMP's worker threads persist across parallel regions, so
// each keeps its buffers from one conv to the next (and from one training
// step to the next); a thread's buffers are freed when it exits.
void* thread_workspace_bytes(int slot, size_t bytes) {
  thread_local WorkspaceSlots ws;
  if (slot < 0 || slot >= WorkspaceSlots::kSlots) throw std::bad_alloc();
  if (bytes > ws.bytes[slot]) {
    // Grow by at least 1.5x so a slowly growing sequence of layers does not
    // re-allocate (and re-fault) on each one. Rounded up to 4 KiB pages.
    size_t cap = std::max(bytes, ws.bytes[slot] + ws.bytes[slot] / 2);
    cap = (cap + 4095) / 4096 * 4096;
    std::free(ws.ptr[slot]);
    ws.ptr[slot] = std::aligned_alloc(64, cap);
    if (!ws.ptr[slot]) {
      ws.bytes[slot] = 0;
      throw std::bad_alloc();
    }
    ws.bytes[slot] = cap;
  }
  return ws.ptr[slot];
}

template void im2col<float>(const float*, const ConvGeom&, int64_t, int64_t, int64_t, int64_t, float*, int64_t);
template void im2col<double>(const double*, const ConvGeom&, int64_t, int64_t, int64_t, int64_t, double*, int64_t);
template void col2im<float>(const float*, const ConvGeom&, int64_t, int64_t, int64_t, int64_t, int64_t, float*);
template void col2im<double>(const double*, const ConvGeom&, int64_t, int64_t, int64_t, int64_t, int64_t, double*);

}  // namespace auxft
