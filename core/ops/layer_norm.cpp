// Layer normalisation over the last dim, as torch.nn.functional.layer_norm(x, (D,), w, b, eps).
//
//   mean_r = 1/D sum_d x[r,d],  var_r = 1/D sum_d (x[r,d] - mean_r)^2  (biased)
//   rstd_r = 1 / sqrt(var_r + eps),  xhat = (x - mean_r) * rstd_r
//   out[r,d] = xhat[r,d] * weight_d + bias_d
//
// VJP, with gw = dout * weight (dout where weight is undefined) and sums over d of row r:
//   x:      dx[r,:]   += rstd_r * (gw - sum(gw)/D - xhat * sum(gw * xhat)/D)
//   weight: dweight_d += sum_r dout[r,d] * xhat[r,d]
//   bias:   dbias_d   += sum_r dout[r,d]
// (the same derivation as batch_norm2d's, docs/derivations/batch_norm2d.md, with
// the statistics taken over a row instead of a channel).
// Saves: x (contiguous alias), mean and rstd per row, the weight values.
// Shapes: x, out (..., D) with R = numel / D rows; weight, bias (D) or undefined.
//
// Parallel over rows for out and dx; dweight/dbias are reductions over rows,
// parallel over column blocks instead, each column summed in row order
// (deterministic, no atomics).
#include <algorithm>
#include <cmath>
#include <vector>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

constexpr const char* kOp = "layer_norm";

// x, out (R,D); w, b (D) or null. Two passes per row (mean, then centred
// variance) in double: rows are short and in cache, and this matches torch.
template <typename T>
void layer_norm_forward(T* out, double* mean, double* rstd, const T* x, const T* w, const T* b,
                        int64_t R, int64_t D, double eps) {
  parallel_for(R, 4 * D, [&](int64_t lo, int64_t hi) {
    for (int64_t r = lo; r < hi; ++r) {
      const T* p = x + r * D;
      double s = 0.0;
      for (int64_t d = 0; d < D; ++d) s += static_cast<double>(p[d]);
      const double m = s / static_cast<double>(D);
      double v = 0.0;
      for (int64_t d = 0; d < D; ++d) {
        const double c = static_cast<double>(p[d]) - m;
        v += c * c;
      }
      // Biased variance (divide by D), as torch's layer_norm.
      const double rs = 1.0 / std::sqrt(v / static_cast<double>(D) + eps);
      mean[r] = m;
      rstd[r] = rs;
      T* o = out + r * D;
      for (int64_t d = 0; d < D; ++d) {
        const double xhat = (static_cast<double>(p[d]) - m) * rs;
        o[d] = static_cast<T>(xhat * (w ? static_cast<double>(w[d]) : 1.0) +
                              (b ? static_cast<double>(b[d]) : 0.0));
      }
    }
  });
}

// dout, x, dx (R,D); dw, db (D) or null; w (D) values or null (= 1).
template <typename T>
void layer_norm_backward(T* dx, T* dw, T* db, const T* dout, const T* x, const double* mean,
                         const double* rstd, const double* w, int64_t R, int64_t D) {
  if (dx) {
    parallel_for(R, 6 * D, [&](int64_t lo, int64_t hi) {
      for (int64_t r = lo; r < hi; ++r) {
        const T* g = dout + r * D;
        const T* p = x + r * D;
        // First pass: the two row sums; second pass: dx (xhat recomputed, not stored).
        double s1 = 0.0, s2 = 0.0;  // sum(gw), sum(gw * xhat)
        for (int64_t d = 0; d < D; ++d) {
          const double gw = static_cast<double>(g[d]) * (w ? w[d] : 1.0);
          s1 += gw;
          s2 += gw * (static_cast<double>(p[d]) - mean[r]) * rstd[r];
        }
        const double a = s1 / static_cast<double>(D), c = s2 / static_cast<double>(D);
        T* o = dx + r * D;
        for (int64_t d = 0; d < D; ++d) {
          const double gw = static_cast<double>(g[d]) * (w ? w[d] : 1.0);
          const double xhat = (static_cast<double>(p[d]) - mean[r]) * rstd[r];
          o[d] += static_cast<T>(rstd[r] * (gw - a - xhat * c));
        }
      }
    });
  }
  if (!dw && !db) return;
  // Column blocks [lo, hi) of D; each thread walks all rows for its block, so
  // column d is always summed over r = 0, 1, ... whatever the thread count.
  // Row-major reads of a contiguous block per row keep this cache-friendly.
  parallel_for(D, 3 * R, [&](int64_t lo, int64_t hi) {
    std::vector<double> aw(static_cast<size_t>(hi - lo), 0.0), ab(static_cast<size_t>(hi - lo), 0.0);
    for (int64_t r = 0; r < R; ++r) {
      const T* g = dout + r * D;
      const T* p = x + r * D;
      for (int64_t d = lo; d < hi; ++d) {
        ab[d - lo] += static_cast<double>(g[d]);
        aw[d - lo] += static_cast<double>(g[d]) * (static_cast<double>(p[d]) - mean[r]) * rstd[r];
      }
    }
    for (int64_t d = lo; d < hi; ++d) {
      if (dw) dw[d] += static_cast<T>(aw[d - lo]);
      if (db) db[d] += static_cast<T>(ab[d - lo]);
    }
  });
}

// Saved statistics are doubles even for float x: they cost R values and keep
// the backward's xhat as accurate as the forward's.
struct LayerNormNode : Node {
  Tensor x;  // contiguous alias of the input
  std::vector<double> mean, rstd, weight;  // weight empty when undefined (= 1)

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    const int64_t D = x.shape().back(), R = x.numel() / D;
    const Tensor g = dout[0].is_contiguous() ? dout[0] : dout[0].contiguous_copy();
    // Undefined dinp slots (inputs needing no grad) are passed as null.
    dispatch_float(name(), x.dtype(), [&](auto tag) {
      using T = decltype(tag);
      layer_norm_backward<T>(dinp[0].defined() ? dinp[0].data<T>() : nullptr,
                             dinp[1].defined() ? dinp[1].data<T>() : nullptr,
                             dinp[2].defined() ? dinp[2].data<T>() : nullptr, g.data<T>(), x.data<T>(),
                             mean.data(), rstd.data(), weight.empty() ? nullptr : weight.data(), R, D);
    });
  }
  void release_saved() override {
    x = Tensor();
    mean = rstd = weight = {};
  }
};

// weight / bias must be (D) with x's dtype; undefined is allowed.
void check_param(const Tensor& t, const char* what, const Tensor& x) {
  if (!t.defined()) return;
  if (t.dim() != 1 || t.shape()[0] != x.shape().back())
    shape_error(kOp, std::string(what) + " has shape " + shape_str(t.shape()) + ", expected [" +
                         std::to_string(x.shape().back()) + "] for x " + shape_str(x.shape()));
  if (t.dtype() != x.dtype())
    shape_error(kOp, std::string(what) + " is " + dtype_name(t.dtype()) + " " + shape_str(t.shape()) +
                         " but x is " + dtype_name(x.dtype()) + " " + shape_str(x.shape()));
}

}  // namespace

// Requires: x (..., D) floating with D > 0; weight, bias (D) of x's dtype or
// undefined; eps >= 0. Ensures: a fresh contiguous output of x's shape.
Tensor layer_norm(const Tensor& x_in, const Tensor& weight, const Tensor& bias, double eps) {
  // D = 0 would divide by zero in the mean; R = 0 (empty batch) is fine.
  if (x_in.dim() < 1 || x_in.shape().back() == 0)
    shape_error(kOp, "x needs a non-empty last dim, got " + shape_str(x_in.shape()));
  check_param(weight, "weight", x_in);
  check_param(bias, "bias", x_in);
  if (!(eps >= 0.0)) shape_error(kOp, "eps must be >= 0, got " + std::to_string(eps));
  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  const Tensor w = weight.defined() && !weight.is_contiguous() ? weight.contiguous_copy() : weight;
  const Tensor b = bias.defined() && !bias.is_contiguous() ? bias.contiguous_copy() : bias;
  const int64_t D = x.shape().back(), R = x.numel() / D;
  // Row statistics, filled by the kernel and kept for backward.
  std::vector<double> mean(R), rstd(R);
  Tensor out = Tensor::empty(x.shape(), x.dtype());
  dispatch_float(kOp, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    layer_norm_forward<T>(out.data<T>(), mean.data(), rstd.data(), x.data<T>(),
                          w.defined() ? w.data<T>() : nullptr, b.defined() ? b.data<T>() : nullptr, R, D,
                          eps);
  });
  if (needs_grad({&x_in, &weight, &bias})) {
    auto node = record_node<LayerNormNode>(OpId::LayerNorm, {&x_in, &weight, &bias}, out);
    node->x = x.detach();
    node->mean = std::move(mean);
    node->rstd = std::move(rstd);
    // Copied: an optimizer step before backward must not change the gradient.
    node->weight = weight.defined() ? weight.to_vector() : std::vector<double>{};
  }
  return out;
}

}  // namespace auxft
