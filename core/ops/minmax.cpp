// Elementwise minimum / maximum of two tensors, with broadcasting.
//
//   minimum(a, b) = a < b ? a : b   a: da += sum_bcast(dout * [a <= b])   b: db += sum_bcast(dout * [a > b])
//   maximum(a, b) = a > b ? a : b   a: da += sum_bcast(dout * [a >= b])   b: db += sum_bcast(dout * [a < b])
//
// Ties send the whole gradient to `a` (torch splits it in halves; ties are a
// measure-zero event for the box losses that use these ops, and a whole
// gradient keeps the VJP an exact sub-gradient). Saves: a, b.
#include "core/autograd/tape.h"
#include "core/kernels/strided.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

// out (shape) = pick(a, b), a/b through broadcast strides.
template <typename T, bool kMax>
void minmax_forward(T* out, const T* a, const T* b, const Shape& shape, const Shape& sa, const Shape& sb) {
  const int64_t r = static_cast<int64_t>(shape.size());
  const int64_t ia = r ? sa[r - 1] : 0, ib = r ? sb[r - 1] : 0;
  for_each_row3(shape, contiguous_strides(shape), sa, sb, [&](int64_t o, int64_t oa, int64_t ob, int64_t n) {
    for (int64_t i = 0; i < n; ++i) {
      const T x = a[oa + i * ia], y = b[ob + i * ib];
      out[o + i] = kMax ? (x >= y ? x : y) : (x <= y ? x : y);
    }
  });
}

// da / db += dout where the operand was picked. Sequential: deterministic sums over broadcast dims.
template <typename T, bool kMax>
void minmax_backward(T* da, T* db, const T* dout, const T* a, const T* b, const Shape& shape, const Shape& sa,
                     const Shape& sb) {
  const int64_t r = static_cast<int64_t>(shape.size());
  const int64_t ia = r ? sa[r - 1] : 0, ib = r ? sb[r - 1] : 0;
  for_each_row3(shape, contiguous_strides(shape), sa, sb, [&](int64_t o, int64_t oa, int64_t ob, int64_t n) {
    for (int64_t i = 0; i < n; ++i) {
      const T x = a[oa + i * ia], y = b[ob + i * ib];
      const bool pick_a = kMax ? x >= y : x <= y;
      if (pick_a && da) da[oa + i * ia] += dout[o + i];
      if (!pick_a && db) db[ob + i * ib] += dout[o + i];
    }
  });
}

template <bool kMax>
struct MinMaxNode : Node {
  Tensor a, b;
  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    const Shape& shape = output_shapes[0];
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      minmax_backward<T, kMax>(dinp[0].defined() ? dinp[0].data<T>() : nullptr,
                               dinp[1].defined() ? dinp[1].data<T>() : nullptr, dout[0].data<T>(), a.data<T>(),
                               b.data<T>(), shape, broadcast_strides(a.shape(), shape),
                               broadcast_strides(b.shape(), shape));
    });
  }
  void release_saved() override { a = Tensor(); b = Tensor(); }
};

template <bool kMax>
Tensor minmax(OpId id, const Tensor& a_in, const Tensor& b_in) {
  const char* op = op_name(id);
  if (a_in.dtype() != b_in.dtype())
    shape_error(op, std::string("dtype mismatch: ") + dtype_name(a_in.dtype()) + " vs " + dtype_name(b_in.dtype()));
  const Shape shape = broadcast_shapes(op, a_in.shape(), b_in.shape());
  Tensor a = a_in.is_contiguous() ? a_in : a_in.contiguous_copy();
  Tensor b = b_in.is_contiguous() ? b_in : b_in.contiguous_copy();
  Tensor out = Tensor::empty(shape, a.dtype());
  dispatch_float(op, a.dtype(), [&](auto tag) {
    using T = decltype(tag);
    minmax_forward<T, kMax>(out.data<T>(), a.data<T>(), b.data<T>(), shape, broadcast_strides(a.shape(), shape),
                            broadcast_strides(b.shape(), shape));
  });
  if (needs_grad({&a_in, &b_in})) {
    auto node = record_node<MinMaxNode<kMax>>(id, {&a_in, &b_in}, out);
    node->a = a.detach();
    node->b = b.detach();
  }
  return out;
}

}  // namespace

Tensor minimum(const Tensor& a, const Tensor& b) { return minmax<false>(OpId::Minimum, a, b); }
Tensor maximum(const Tensor& a, const Tensor& b) { return minmax<true>(OpId::Maximum, a, b); }

}  // namespace auxft
