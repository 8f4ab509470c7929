// Split along one dim into pieces of given sizes, as torch.split(x, sizes, dim),
// and chunk(x, n, dim) on top of it, as torch.chunk.
//
//   out_k = x[..., off_k : off_k + sizes[k], ...] along dim   (off_k = sum_{j<k} sizes[j])
//   x: dx[..., off_k : off_k + sizes[k], ...] += dout_k      for every k whose dout_k is defined
//      (an output nobody used has no gradient: it contributes zero)
//
// One Node with several outputs. Saves nothing but the sizes.
// Shapes: x (..., S, ...) with S = sum(sizes) at dim; out_k has sizes[k] there.
//
// Outputs are contiguous COPIES, not views (STYLE R5 lists split among the
// views; this is a deliberate deviation). Every consumer kernel needs
// contiguous input, and a channel slice of an (N,C,H,W) batch is contiguous
// only when N = 1, so a view would only move the copy into each consumer:
// C2f's last chunk feeds two consumers (the next Bottleneck and the final
// concat) and would then be copied twice. A copy here costs one pass, is
// independent of N, and leaves outputs safe to modify without touching x.
//
// Layout: with outer = prod(sizes before dim), inner = prod(sizes after dim),
// x is (outer, S*inner) and out_k is (outer, sizes[k]*inner); the work is split
// flat over each output's elements so that N = 1 batches still use both cores.
#include <algorithm>
#include <cstring>
#include <numeric>
#include <vector>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

constexpr const char* kOp = "split";

// out (outer, blk) = x[:, off : off+blk] of a (outer, x_blk) matrix; esz bytes per element.
void split_forward(char* out, const char* x, int64_t outer, int64_t blk, int64_t x_blk, int64_t off,
                   size_t esz) {
  parallel_block_runs(outer, blk, [&](int64_t o, int64_t j, int64_t len) {
    std::memcpy(out + (o * blk + j) * esz, x + (o * x_blk + off + j) * esz, static_cast<size_t>(len) * esz);
  });
}

// dx[:, off : off+blk] += dout (outer, blk), dx being (outer, x_blk).
template <typename T>
void split_backward(T* dx, const T* dout, int64_t outer, int64_t blk, int64_t x_blk, int64_t off) {
  parallel_block_runs(outer, blk, [&](int64_t o, int64_t j, int64_t len) {
    T* d = dx + o * x_blk + off + j;
    const T* g = dout + o * blk + j;
    for (int64_t i = 0; i < len; ++i) d[i] += g[i];
  });
}

// Backward only needs where each piece sits in x.
struct SplitNode : Node {
  std::vector<int64_t> sizes;
  int64_t outer = 1, inner = 1, total = 0;

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    dispatch_float(name(), dinp[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      int64_t off = 0;
      for (size_t k = 0; k < sizes.size(); ++k) {
        if (dout[k].defined()) {  // undefined: output k received no gradient (zero)
          const Tensor g = dout[k].is_contiguous() ? dout[k] : dout[k].contiguous_copy();
          split_backward<T>(dinp[0].data<T>(), g.data<T>(), outer, sizes[k] * inner, total * inner, off);
        }
        off += sizes[k] * inner;
      }
    });
  }
};

}  // namespace

// Requires: x of rank >= 1 (f32, f64 or i64); sizes >= 0 summing to x.size(dim).
// Ensures: one fresh contiguous tensor per size, in order.
std::vector<Tensor> split(const Tensor& x_in, const std::vector<int64_t>& sizes, int64_t dim) {
  if (x_in.dim() == 0) shape_error(kOp, "cannot split a zero-dim tensor (shape [])");
  const int64_t d = wrap_dim(kOp, dim, x_in.dim());
  const Shape& s = x_in.shape();
  for (int64_t k : sizes)
    if (k < 0) shape_error(kOp, "negative size in " + shape_str(sizes) + " for x " + shape_str(s));
  const int64_t sum = std::accumulate(sizes.begin(), sizes.end(), int64_t{0});
  if (sum != s[d])
    shape_error(kOp, "sizes " + shape_str(sizes) + " sum to " + std::to_string(sum) + " but dim " +
                         std::to_string(d) + " of x " + shape_str(s) + " has size " + std::to_string(s[d]));
  int64_t outer = 1, inner = 1;
  for (int64_t i = 0; i < d; ++i) outer *= s[i];
  for (int64_t i = d + 1; i < x_in.dim(); ++i) inner *= s[i];

  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  const size_t esz = dtype_size(x.dtype());
  std::vector<Tensor> outs;
  int64_t off = 0;
  for (int64_t k : sizes) {
    Shape shape = s;
    shape[d] = k;
    Tensor out = Tensor::empty(shape, x.dtype());
    split_forward(static_cast<char*>(out.raw_data()), static_cast<const char*>(x.raw_data()), outer,
                  k * inner, s[d] * inner, off, esz);
    off += k * inner;
    outs.push_back(out);
  }

  // A single node owns all outputs (output_nr k = piece k), so backward runs
  // once, after every consumer of every piece has contributed.
  if (!outs.empty() && needs_grad({&x_in})) {
    auto node = std::make_shared<SplitNode>();
    node->sizes = sizes;
    node->outer = outer;
    node->inner = inner;
    node->total = s[d];
    std::vector<Tensor*> out_ptrs;
    for (Tensor& o : outs) out_ptrs.push_back(&o);
    record(node, OpId::Split, {&x_in}, out_ptrs);
  }
  return outs;
}

// torch.chunk: pieces of ceil(S / chunks) along dim, the last one smaller; so
// there may be fewer than `chunks` pieces (S = 6, chunks = 4 gives 2, 2, 2).
std::vector<Tensor> chunk(const Tensor& x, int64_t chunks, int64_t dim) {
  if (chunks <= 0)
    shape_error("chunk", "chunks must be > 0, got " + std::to_string(chunks) + " for x " + shape_str(x.shape()));
  if (x.dim() == 0) shape_error("chunk", "cannot chunk a zero-dim tensor (shape [])");
  const int64_t d = wrap_dim("chunk", dim, x.dim());
  const int64_t S = x.shape()[d];
  const int64_t step = (S + chunks - 1) / chunks;
  if (step == 0) return split(x, std::vector<int64_t>(chunks, 0), d);  // S = 0: `chunks` empty pieces, as torch
  std::vector<int64_t> sizes;
  for (int64_t start = 0; start < S; start += step) sizes.push_back(std::min(step, S - start));
  return split(x, sizes, d);
}

}  // namespace auxft
