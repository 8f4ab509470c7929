// The separable resampling kernel shared by interpolate_area / _bilinear /
// _bicubic (interpolate_separable.h). Per (n, c) plane, with row table
// (ri, R) and column table (ci, K), two 1-D passes through a scratch plane:
//
//   columns:  tmp[h, ow]  = sum_b K[ow, b] * x[h, ci(ow, b)]         (a gather)
//   rows:     out[oh, ow] = sum_a R[oh, a] * tmp[ri(oh, a), ow]      (row axpys)
//
// either in this order (tmp (H, OW), when H <= OH) or rows first (tmp (OH, W)),
// whichever runs the gather over fewer rows. Same value up to rounding.
// On scratch planes of 8 rows or more the column pass runs on the transposed
// plane as row axpys (vectorised), with bitwise the same result.
//
// VJP (the exact adjoint: the same passes transposed, in reverse order), e.g.
// for columns first:
//   dtmp[ri(oh, a), ow] += R[oh, a] * dout[oh, ow]
//   x: dinp[h, ci(ow, b)] += K[ow, b] * dtmp[h, ow]
//
// Saves: only the two tables (no tensors). Shapes: x (N,C,H,W) -> out
// (N,C,OH,OW); the tables have in = H / W and out = OH / OW.
// Determinism: planes are independent, so parallel_for splits over N*C only
// and each plane is reduced in a fixed order by one thread.
#include "core/ops/interpolate_separable.h"

#include <algorithm>
#include <string>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"

namespace auxft::interp {
namespace {

// The table with its weights in the kernel's scalar type. The weights are
// computed in double and rounded once, so float32 results carry no error
// from the source coordinates (torch's float path does; see the .md).
template <typename T>
struct Taps {
  const int64_t* index;
  const int32_t* count;
  std::vector<T> weight;
  int64_t taps;

  explicit Taps(const AxisTable& t)
      : index(t.index.data()), count(t.count.data()), weight(t.weight.begin(), t.weight.end()),
        taps(t.taps) {}
};

// ---- one plane, one axis ----------------------------------------------------
// Along rows: whole-row axpys, contiguous in the row length L (vectorises).
//   out (t.out, L) = sum_a w * in[index, :]     in (t.in, L)
template <typename T>
void rows_apply(T* out, const T* in, const Taps<T>& t, int64_t n_out, int64_t L) {
  for (int64_t o = 0; o < n_out; ++o) {
    const int64_t* idx = t.index + o * t.taps;
    const T* w = t.weight.data() + o * t.taps;
    T* orow = out + o * L;
    const T* i0 = in + idx[0] * L;
    for (int64_t l = 0; l < L; ++l) orow[l] = w[0] * i0[l];
    for (int32_t a = 1; a < t.count[o]; ++a) {
      const T* ia = in + idx[a] * L;
      const T wa = w[a];
      for (int64_t l = 0; l < L; ++l) orow[l] += wa * ia[l];
    }
  }
}
// Adjoint of rows_apply: din (t.in, L) += scatter of dout (t.out, L).
template <typename T>
void rows_adjoint(T* din, const T* dout, const Taps<T>& t, int64_t n_out, int64_t L) {
  for (int64_t o = 0; o < n_out; ++o) {
    const int64_t* idx = t.index + o * t.taps;
    const T* w = t.weight.data() + o * t.taps;
    const T* g = dout + o * L;
    for (int32_t a = 0; a < t.count[o]; ++a) {
      T* d = din + idx[a] * L;
      const T wa = w[a];
      for (int64_t l = 0; l < L; ++l) d[l] += wa * g[l];
    }
  }
}
// Along columns: a gather per output element.
//   out (R, OW)[r, ow] = sum_b w * in[r, index]     in (R, W)
template <typename T>
void cols_apply(T* out, const T* in, const Taps<T>& t, int64_t R, int64_t W, int64_t OW) {
  for (int64_t r = 0; r < R; ++r) {
    const T* ir = in + r * W;
    T* orow = out + r * OW;
    for (int64_t o = 0; o < OW; ++o) {
      const int64_t* idx = t.index + o * t.taps;
      const T* w = t.weight.data() + o * t.taps;
      T acc = w[0] * ir[idx[0]];
      for (int32_t b = 1; b < t.count[o]; ++b) acc += w[b] * ir[idx[b]];
      orow[o] = acc;
    }
  }
}
// Adjoint of cols_apply: din (R, W) += scatter of dout (R, OW).
template <typename T>
void cols_adjoint(T* din, const T* dout, const Taps<T>& t, int64_t R, int64_t W, int64_t OW) {
  for (int64_t r = 0; r < R; ++r) {
    const T* g = dout + r * OW;
    T* d = din + r * W;
    for (int64_t o = 0; o < OW; ++o) {
      const int64_t* idx = t.index + o * t.taps;
      const T* w = t.weight.data() + o * t.taps;
      for (int32_t b = 0; b < t.count[o]; ++b) d[idx[b]] += w[b] * g[o];
    }
  }
}

// The column pass on planes of at least kMinTransposedRows rows runs on the
// transposed plane: a gather / scatter along a row becomes whole-row axpys
// (rows_apply / rows_adjoint with the column table, vectorised over the R
// rows) at the price of transposing the plane in and out. Each element still
// sums the same products in the same (output, tap) order, starting from the
// same value, so both paths give bitwise the same result.
constexpr int64_t kMinTransposedRows = 8;

// dst (C, R) = src (R, C) transposed.
template <typename T>
void transpose(T* dst, const T* src, int64_t R, int64_t C) {
  for (int64_t r = 0; r < R; ++r)
    for (int64_t c = 0; c < C; ++c) dst[c * R + r] = src[r * C + c];
}

// Per-thread scratch of the transposed column passes, sized on first use.
template <typename T>
struct TransposeScratch {
  std::vector<T> a, b;
  void reserve(size_t na, size_t nb) {
    if (a.size() < na) a.resize(na);
    if (b.size() < nb) b.resize(nb);
  }
};

// cols_apply, out (R, OW) from in (R, W).
template <typename T>
void cols_apply_any(T* out, const T* in, const Taps<T>& t, int64_t R, int64_t W, int64_t OW,
                    TransposeScratch<T>& s) {
  if (R < kMinTransposedRows) return cols_apply(out, in, t, R, W, OW);
  s.reserve(static_cast<size_t>(W * R), static_cast<size_t>(OW * R));
  transpose(s.a.data(), in, R, W);            // (W, R)
  rows_apply(s.b.data(), s.a.data(), t, OW, R);  // (OW, R)
  transpose(out, s.b.data(), OW, R);
}

// cols_adjoint, din (R, W) += from dout (R, OW).
template <typename T>
void cols_adjoint_any(T* din, const T* dout, const Taps<T>& t, int64_t R, int64_t W, int64_t OW,
                      TransposeScratch<T>& s) {
  if (R < kMinTransposedRows) return cols_adjoint(din, dout, t, R, W, OW);
  s.reserve(static_cast<size_t>(OW * R), static_cast<size_t>(W * R));
  transpose(s.a.data(), dout, R, OW);            // (OW, R)
  transpose(s.b.data(), din, R, W);              // (W, R): the sums start from din
  rows_adjoint(s.b.data(), s.a.data(), t, OW, R);
  transpose(din, s.b.data(), W, R);
}

// Both passes' tables, their order and the per-plane cost, shared by the
// forward and its adjoint. The column pass is the slow (gather) one, so it
// runs on the smaller of the two row counts: first when rows are upsampled
// (H <= OH, scratch (H, OW)), else last (scratch (OH, W)).
template <typename T>
struct Passes {
  int64_t H, OH, W, OW;
  Taps<T> rows, cols;
  bool cfirst;

  Passes(const AxisTable& rows_t, const AxisTable& cols_t)
      : H(rows_t.in), OH(rows_t.out), W(cols_t.in), OW(cols_t.out), rows(rows_t), cols(cols_t),
        cfirst(rows_t.in <= rows_t.out) {}
  int64_t cost() const {
    return cfirst ? H * OW * cols.taps + OH * OW * rows.taps : OH * W * rows.taps + OH * OW * cols.taps;
  }
  size_t scratch() const { return static_cast<size_t>(cfirst ? H * OW : OH * W); }
};

// x (P,H,W) -> out (P,OH,OW), P = N*C planes, all contiguous.
template <typename T>
void resample_forward(T* out, const T* x, int64_t planes, const AxisTable& rows_t,
                      const AxisTable& cols_t) {
  const Passes<T> ps(rows_t, cols_t);
  parallel_for(planes, ps.cost(), [&](int64_t p0, int64_t p1) {
    // Bound inside the lambda: clang < 16 cannot capture structured bindings.
    const auto& [H, OH, W, OW, rows, cols, cfirst] = ps;
    // One scratch plane per thread block, reused for all of its planes.
    std::vector<T> tmp(ps.scratch());
    TransposeScratch<T> ts;
    for (int64_t p = p0; p < p1; ++p) {
      const T* xp = x + p * H * W;
      T* op = out + p * OH * OW;
      if (cfirst) {
        cols_apply_any(tmp.data(), xp, cols, H, W, OW, ts);  // tmp (H, OW)
        rows_apply(op, tmp.data(), rows, OH, OW);
      } else {
        rows_apply(tmp.data(), xp, rows, OH, W);     // tmp (OH, W)
        cols_apply_any(op, tmp.data(), cols, OH, W, OW, ts);
      }
    }
  });
}

// dinp (P,H,W) += adjoint applied to dout (P,OH,OW): the forward's passes
// transposed, in reverse order.
template <typename T>
void resample_backward(T* dinp, const T* dout, int64_t planes, const AxisTable& rows_t,
                       const AxisTable& cols_t) {
  const Passes<T> ps(rows_t, cols_t);
  parallel_for(planes, ps.cost(), [&](int64_t p0, int64_t p1) {
    // Bound inside the lambda: clang < 16 cannot capture structured bindings.
    const auto& [H, OH, W, OW, rows, cols, cfirst] = ps;
    std::vector<T> dtmp(ps.scratch());
    TransposeScratch<T> ts;
    for (int64_t p = p0; p < p1; ++p) {
      const T* gp = dout + p * OH * OW;
      T* dp = dinp + p * H * W;
      // The first adjoint pass scatters (+=) into dtmp, so it starts at zero;
      // the second adds into dinp, which already holds earlier gradients.
      std::fill(dtmp.begin(), dtmp.end(), T(0));
      if (cfirst) {
        rows_adjoint(dtmp.data(), gp, rows, OH, OW);  // dtmp (H, OW)
        cols_adjoint_any(dp, dtmp.data(), cols, H, W, OW, ts);
      } else {
        cols_adjoint_any(dtmp.data(), gp, cols, OH, W, OW, ts);  // dtmp (OH, W)
        rows_adjoint(dp, dtmp.data(), rows, OH, W);
      }
    }
  });
}

struct ResampleNode : Node {
  AxisTable rows, cols;
  int64_t planes = 0;

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      // The engine passes contiguous cotangents; the copy is only a guard.
      const Tensor g = dout[0].is_contiguous() ? dout[0] : dout[0].contiguous_copy();
      resample_backward<T>(dinp[0].data<T>(), g.data<T>(), planes, rows, cols);
    });
  }
  void release_saved() override {
    rows = AxisTable();
    cols = AxisTable();
  }
};

std::string size_str(std::array<int64_t, 2> size) {
  // Built by appending: "[" + std::string&& trips gcc 12's -Wrestrict false positive.
  std::string s = "[";
  s += std::to_string(size[0]);
  s += ", ";
  s += std::to_string(size[1]);
  s += "]";
  return s;
}

}  // namespace

void check_interpolate_args(const char* op, const Tensor& x, std::array<int64_t, 2> size) {
  if (!x.defined()) shape_error(op, "undefined input");
  if (x.dim() != 4)
    shape_error(op, "expected x of rank 4 (N,C,H,W), got " + shape_str(x.shape()) +
                        " (output size " + size_str(size) + ")");
  if (x.dtype() != DType::f32 && x.dtype() != DType::f64)
    shape_error(op, std::string("expected a floating input, got ") + dtype_name(x.dtype()) + " " +
                        shape_str(x.shape()));
  if (size[0] <= 0 || size[1] <= 0)
    shape_error(op, "output size must be positive, got " + size_str(size) + " for x " +
                        shape_str(x.shape()));
  if (x.size(2) <= 0 || x.size(3) <= 0)
    shape_error(op, "input spatial size must be positive, got x " + shape_str(x.shape()) +
                        " (output size " + size_str(size) + ")");
}

Tensor resample_separable(OpId id, const Tensor& x_in, AxisTable rows, AxisTable cols) {
  // Kernels address planes as dense (H, W) blocks: materialise views first.
  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  const int64_t N = x.size(0), C = x.size(1);
  Tensor out = Tensor::empty({N, C, rows.out, cols.out}, x.dtype());
  dispatch_float(op_name(id), x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    resample_forward<T>(out.data<T>(), x.data<T>(), N * C, rows, cols);
  });
  if (needs_grad({&x_in})) {
    // The node keeps the tables (a few KB), not x: the op is linear in x.
    auto node = record_node<ResampleNode>(id, {&x_in}, out);
    node->rows = std::move(rows);
    node->cols = std::move(cols);
    node->planes = N * C;
  }
  return out;
}

}  // namespace auxft::interp
