// Concatenation along one dim, as torch.cat(xs, dim).
//
//   out = [x_0, x_1, ..., x_{K-1}] along dim;  out.size(dim) = sum_k x_k.size(dim)
//   x_k: dx_k += dout[..., off_k : off_k + x_k.size(dim), ...]   (off_k = sum_{j<k} x_j.size(dim))
//
// Saves nothing but the sizes along dim. Shapes: every x_k has the same rank
// and dtype, and the same sizes as x_0 in every dim but `dim`.
//
// Layout: with outer = prod(sizes before dim) and inner = prod(sizes after
// dim), x_k is a (outer, S_k * inner) matrix and out a (outer, S * inner) one,
// so forward and backward move contiguous row segments. YOLOv8 concatenates
// channels of N=1..16 images, i.e. few, long segments: the work is split flat
// over each input's elements (not over outer), so two threads help even at N=1.
// Inputs are handled one after another, so an input passed twice (concat({x, x}))
// gets its two gradient contributions added in a fixed order, without races.
#include <algorithm>
#include <cstring>
#include <vector>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

constexpr const char* kOp = "concat";

// out (outer, S*inner) bytes; x (outer, blk) with blk = S_k*inner, placed at column off.
// Element-size agnostic (esz bytes), so i64 tensors concatenate too.
void concat_forward(char* out, const char* x, int64_t outer, int64_t blk, int64_t out_blk, int64_t off,
                    size_t esz) {
  parallel_block_runs(outer, blk, [&](int64_t o, int64_t j, int64_t len) {
    std::memcpy(out + (o * out_blk + off + j) * esz, x + (o * blk + j) * esz, static_cast<size_t>(len) * esz);
  });
}

// dx (outer, blk) += dout[:, off : off+blk] of a (outer, out_blk) matrix.
template <typename T>
void concat_backward(T* dx, const T* dout, int64_t outer, int64_t blk, int64_t out_blk, int64_t off) {
  parallel_block_runs(outer, blk, [&](int64_t o, int64_t j, int64_t len) {
    T* d = dx + o * blk + j;
    const T* g = dout + o * out_blk + off + j;
    for (int64_t i = 0; i < len; ++i) d[i] += g[i];
  });
}

// Backward only needs where each input sits in the output.
struct ConcatNode : Node {
  std::vector<int64_t> sizes;  // x_k.size(dim)
  int64_t outer = 1, inner = 1, total = 0;

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    const Tensor g = dout[0].is_contiguous() ? dout[0] : dout[0].contiguous_copy();
    dispatch_float(name(), g.dtype(), [&](auto tag) {
      using T = decltype(tag);
      int64_t off = 0;
      for (size_t k = 0; k < sizes.size(); ++k) {
        if (dinp[k].defined())
          concat_backward<T>(dinp[k].data<T>(), g.data<T>(), outer, sizes[k] * inner, total * inner, off);
        off += sizes[k] * inner;
      }
    });
  }
};

}  // namespace

// Requires: at least one tensor; all of one dtype (f32, f64 or i64) and rank
// >= 1, equal in every dim but `dim`. Ensures: a fresh contiguous output.
Tensor concat(const std::vector<Tensor>& xs, int64_t dim) {
  if (xs.empty()) shape_error(kOp, "needs at least one tensor");
  for (size_t k = 0; k < xs.size(); ++k)
    if (!xs[k].defined()) shape_error(kOp, "input " + std::to_string(k) + " is undefined");
  const Tensor& x0 = xs[0];
  if (x0.dim() == 0) shape_error(kOp, "zero-dim tensors cannot be concatenated (input 0 has shape [])");
  const int64_t rank = x0.dim();
  const int64_t d = wrap_dim(kOp, dim, rank);
  Shape out_shape = x0.shape();
  out_shape[d] = 0;
  for (size_t k = 0; k < xs.size(); ++k) {
    const Tensor& x = xs[k];
    if (x.dtype() != x0.dtype())
      shape_error(kOp, "input " + std::to_string(k) + " is " + dtype_name(x.dtype()) + " " +
                           shape_str(x.shape()) + " but input 0 is " + dtype_name(x0.dtype()) + " " +
                           shape_str(x0.shape()));
    // Same rank, and equal sizes in every dim but d.
    bool match = x.dim() == rank;
    for (int64_t i = 0; match && i < rank; ++i) match = i == d || x.shape()[i] == x0.shape()[i];
    if (!match)
      shape_error(kOp, "input " + std::to_string(k) + " has shape " + shape_str(x.shape()) +
                           " but input 0 has " + shape_str(x0.shape()) + "; all dims except dim " +
                           std::to_string(d) + " must match");
    out_shape[d] += x.shape()[d];
  }
  // View every tensor as a (outer, size_along_dim * inner) matrix.
  int64_t outer = 1, inner = 1;
  for (int64_t i = 0; i < d; ++i) outer *= out_shape[i];
  for (int64_t i = d + 1; i < rank; ++i) inner *= out_shape[i];

  Tensor out = Tensor::empty(out_shape, x0.dtype());
  const size_t esz = dtype_size(x0.dtype());
  int64_t off = 0;
  // Inputs are placed one after another; off is input k's column offset.
  for (const Tensor& x_in : xs) {
    const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
    const int64_t blk = x.shape()[d] * inner;
    concat_forward(static_cast<char*>(out.raw_data()), static_cast<const char*>(x.raw_data()), outer, blk,
                   out_shape[d] * inner, off, esz);
    off += blk;
  }

  // One node, one input edge per tensor (inputs without grad get no slot).
  if (needs_grad(xs)) {
    auto node = std::make_shared<ConcatNode>();
    std::vector<const Tensor*> inputs;
    for (const Tensor& x : xs) {
      inputs.push_back(&x);
      node->sizes.push_back(x.shape()[d]);
    }
    node->outer = outer;
    node->inner = inner;
    node->total = out_shape[d];
    record(node, OpId::Concat, inputs, {&out});
  }
  return out;
}

}  // namespace auxft
