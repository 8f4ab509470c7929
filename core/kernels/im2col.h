// im2col / col2im for 2-D convolution (NCHW, one image at a time), and the
// per-thread workspace that holds the column buffers.
//
// Geometry: input (C, H, W), kernel (KH, KW), stride (SH, SW), zero padding
// (PH, PW), output (OH, OW) with OH = (H + 2 PH - KH) / SH + 1 (likewise OW).
// The column matrix has one row per (c, kh, kw), c-major, i.e. row
// r = (c * KH + kh) * KW + kw (the order of a (OC, C, KH, KW) weight's
// columns), and one column per output pixel p = oh * OW + ow:
//   col[r][p] = x[c][oh*SH - PH + kh][ow*SW - PW + kw]   (0 outside the image)
// Both functions work on a sub-block: channels [c0, c1) (rows
// (c - c0) * KH * KW + ...) and pixels [p0, p1) (columns p - p0), with
// leading dimension ldcol >= p1 - p0. This lets a caller tile the column
// matrix so that a tile stays in L2 while the GEMM consumes it.
#pragma once

#include <cstddef>
#include <cstdint>

namespace auxft {

struct ConvGeom {
  int64_t C, H, W;     // input
  int64_t KH, KW;      // kernel
  int64_t SH, SW;      // stride
  int64_t PH, PW;      // padding
  int64_t OH, OW;      // output
  int64_t kernel_area() const { return KH * KW; }
  int64_t pixels() const { return OH * OW; }
};

// col (rows (c1-c0)*KH*KW, cols p1-p0, leading dim ldcol) = the block above.
// x: one image (C, H, W), contiguous. Writes every entry of the block.
template <typename T>
void im2col(const T* x, const ConvGeom& g, int64_t c0, int64_t c1, int64_t p0, int64_t p1, T* col,
            int64_t ldcol);

// dx (C, H, W) += the transpose of im2col applied to the block: every col
// entry is added to the input pixel it was read from (padding entries are
// dropped). Touches only channels [c0, c1) of dx. Sequential, fixed order.
template <typename T>
void col2im(const T* col, const ConvGeom& g, int64_t c0, int64_t c1, int64_t p0, int64_t p1,
            int64_t ldcol, T* dx);

// A per-thread, grow-only scratch buffer of at least n elements of T
// (64-byte aligned), one per slot (0..3). It is reused across calls, so its
// pages are faulted in once rather than on every conv (a fresh 4 KiB page
// costs ~11 us here). Valid until the next call with the same slot on the
// same thread; contents are unspecified.
void* thread_workspace_bytes(int slot, size_t bytes);
template <typename T>
T* thread_workspace(int slot, size_t n) {
  return static_cast<T*>(thread_workspace_bytes(slot, n * sizeof(T)));
}

}  // namespace auxft
