// Elementwise binary ops with numpy broadcasting.
//
//   add(a, b) = a + b     a: da += sum_bcast(dout)          b: db += sum_bcast(dout)
//   sub(a, b) = a - b     a: da += sum_bcast(dout)          b: db -= sum_bcast(dout)
//   mul(a, b) = a * b     a: da += sum_bcast(dout * b)      b: db += sum_bcast(dout * a)
//   div(a, b) = a / b     a: da += sum_bcast(dout / b)      b: db -= sum_bcast(dout * a / b^2)
//
// sum_bcast sums over the dims along which the operand was broadcast, back to
// its own shape. Saves: the operands that the VJP needs (mul, div).
// Shapes: a, b broadcast to out; every pointer below is contiguous in its own
// shape and addressed through broadcast strides (0 on stretched dims).
#include <algorithm>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/kernels/strided.h"
#include "core/ops/ops.h"

namespace auxft {

Shape broadcast_shapes(const char* op, const Shape& a, const Shape& b) {
  const size_t rank = std::max(a.size(), b.size());
  Shape out(rank);
  for (size_t i = 0; i < rank; ++i) {
    const int64_t da = i < rank - a.size() ? 1 : a[i - (rank - a.size())];
    const int64_t db = i < rank - b.size() ? 1 : b[i - (rank - b.size())];
    if (da != db && da != 1 && db != 1)
      shape_error(op, "shapes " + shape_str(a) + " and " + shape_str(b) + " do not broadcast");
    out[i] = da == 1 ? db : da;
  }
  return out;
}

namespace {

enum class BinaryKind { add, sub, mul, div };

template <typename T>
inline T apply(BinaryKind k, T a, T b) {
  switch (k) {
    case BinaryKind::add: return a + b;
    case BinaryKind::sub: return a - b;
    case BinaryKind::mul: return a * b;
    case BinaryKind::div: return a / b;
  }
  return T(0);
}

// out (shape) = a op b, a/b read through broadcast strides sa/sb.
template <typename T>
void binary_forward(BinaryKind k, T* out, const T* a, const T* b, const Shape& shape,
                    const Shape& sa, const Shape& sb) {
  const int64_t n = numel_of(shape);
  if (sa == contiguous_strides(shape) && sb == sa) {  // same shapes: flat loop
    parallel_for(n, 1, [&](int64_t lo, int64_t hi) {
      for (int64_t i = lo; i < hi; ++i) out[i] = apply(k, a[i], b[i]);
    });
    return;
  }
  const int64_t r = static_cast<int64_t>(shape.size());
  const int64_t ia = r ? sa[r - 1] : 0, ib = r ? sb[r - 1] : 0;
  for_each_row3(shape, contiguous_strides(shape), sa, sb,
                [&](int64_t o, int64_t oa, int64_t ob, int64_t len) {
                  for (int64_t i = 0; i < len; ++i)
                    out[o + i] = apply(k, a[oa + i * ia], b[ob + i * ib]);
                });
}

// d_self (self's shape, through broadcast strides s_self) += dout * factor(self, other)
// where factor is 1 (add/sub with sign), other (mul), 1/other or -self/other^2 (div).
// Sequential over broadcast dims, so reductions are deterministic.
enum class GradTerm { plus, minus, times_other, over_other, div_rhs };

template <typename T>
void binary_backward(GradTerm term, T* dself, const T* dout, const T* self, const T* other,
                     const Shape& shape, const Shape& s_self, const Shape& s_other) {
  auto g = [term](T d, T x, T y) -> T {
    switch (term) {
      case GradTerm::plus: return d;
      case GradTerm::minus: return -d;
      case GradTerm::times_other: return d * y;
      case GradTerm::over_other: return d / y;
      case GradTerm::div_rhs: return -d * y / (x * x);  // self = b, other = a
    }
    return T(0);
  };
  const int64_t n = numel_of(shape);
  const Shape so = contiguous_strides(shape);
  if (s_self == so && s_other == so) {
    parallel_for(n, 1, [&](int64_t lo, int64_t hi) {
      for (int64_t i = lo; i < hi; ++i)
        dself[i] += g(dout[i], self ? self[i] : T(0), other ? other[i] : T(0));
    });
    return;
  }
  const int64_t r = static_cast<int64_t>(shape.size());
  const int64_t is = r ? s_self[r - 1] : 0, io = r ? s_other[r - 1] : 0;
  for_each_row3(shape, so, s_self, s_other, [&](int64_t o, int64_t os, int64_t oo, int64_t len) {
    for (int64_t i = 0; i < len; ++i)
      dself[os + i * is] += g(dout[o + i], self ? self[os + i * is] : T(0),
                              other ? other[oo + i * io] : T(0));
  });
}

struct BinaryNode : Node {
  BinaryKind kind;
  Tensor a, b;  // saved for mul/div only
  Shape out_shape;

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    const Shape& sa_shape = inputs[0].shape;
    const Shape& sb_shape = inputs[1].shape;
    const Shape sa = broadcast_strides(sa_shape, out_shape);
    const Shape sb = broadcast_strides(sb_shape, out_shape);
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      const T* g = dout[0].data<T>();
      const T* pa = a.defined() ? a.data<T>() : nullptr;
      const T* pb = b.defined() ? b.data<T>() : nullptr;
      if (dinp[0].defined()) {
        GradTerm t = kind == BinaryKind::mul   ? GradTerm::times_other
                     : kind == BinaryKind::div ? GradTerm::over_other
                                               : GradTerm::plus;
        binary_backward<T>(t, dinp[0].data<T>(), g, pa, pb, out_shape, sa, sb);
      }
      if (dinp[1].defined()) {
        GradTerm t = kind == BinaryKind::mul   ? GradTerm::times_other
                     : kind == BinaryKind::div ? GradTerm::div_rhs
                     : kind == BinaryKind::sub ? GradTerm::minus
                                               : GradTerm::plus;
        binary_backward<T>(t, dinp[1].data<T>(), g, pb, pa, out_shape, sb, sa);
      }
    });
  }
  void release_saved() override { a = Tensor(); b = Tensor(); }
};

Tensor binary_op(BinaryKind kind, OpId id, const Tensor& a_in, const Tensor& b_in) {
  const char* op = op_name(id);
  if (a_in.dtype() != b_in.dtype())
    shape_error(op, std::string("dtype mismatch: ") + dtype_name(a_in.dtype()) + " " +
                        shape_str(a_in.shape()) + " vs " + dtype_name(b_in.dtype()) + " " +
                        shape_str(b_in.shape()));
  const Shape out_shape = broadcast_shapes(op, a_in.shape(), b_in.shape());
  Tensor a = a_in.is_contiguous() ? a_in : a_in.contiguous_copy();
  Tensor b = b_in.is_contiguous() ? b_in : b_in.contiguous_copy();
  Tensor out = Tensor::empty(out_shape, a.dtype());
  dispatch_float(op, a.dtype(), [&](auto tag) {
    using T = decltype(tag);
    binary_forward<T>(kind, out.data<T>(), a.data<T>(), b.data<T>(), out_shape,
                      broadcast_strides(a.shape(), out_shape), broadcast_strides(b.shape(), out_shape));
  });
  if (needs_grad({&a_in, &b_in})) {
    auto node = record_node<BinaryNode>(id, {&a_in, &b_in}, out);
    node->kind = kind;
    node->out_shape = out_shape;
    if (kind == BinaryKind::mul || kind == BinaryKind::div) {
      node->a = a.detach();
      node->b = b.detach();
    }
  }
  return out;
}

}  // namespace

Tensor add(const Tensor& a, const Tensor& b) { return binary_op(BinaryKind::add, OpId::Add, a, b); }
Tensor sub(const Tensor& a, const Tensor& b) { return binary_op(BinaryKind::sub, OpId::Sub, a, b); }
Tensor mul(const Tensor& a, const Tensor& b) { return binary_op(BinaryKind::mul, OpId::Mul, a, b); }
Tensor div(const Tensor& a, const Tensor& b) { return binary_op(BinaryKind::div, OpId::Div, a, b); }

}  // namespace auxft
