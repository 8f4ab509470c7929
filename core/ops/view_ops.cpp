// View ops: the output shares storage with the input (no copy), except
// contiguous() of a non-contiguous input and reshape() of one.
//
//   permute(x, p)      out[i_p0, ..., i_pk] = x[i_0, ..., i_k]   x: dx += permute(dout, p^-1)
//   reshape(x, s)      same elements, new shape                    x: dx += reshape(dout, x.shape)
//   narrow(x, d, s, l) out = x[..., s:s+l, ...] along d           x: dx[..., s:s+l, ...] += dout
//   contiguous(x)      same values, contiguous layout              x: dx += dout
//   expand(x, s)       size-1 dims stretched (stride 0)            x: dx += sum of dout over stretched dims
//
// Saves nothing (only the view geometry). Gradient buffers are contiguous in
// the input's logical shape, so every backward is "add dout into a strided
// view of dx": accumulate_into_view below.
#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/kernels/strided.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

// dst (addressed with dst_strides from base + dst_offset, logical shape
// `shape`) += src (contiguous, `shape`). Sequential when dst has stride-0
// dims (several src elements add into one dst element).
template <typename T>
void accumulate_into_view(T* dst, const Shape& dst_strides, const T* src, const Shape& shape) {
  const int64_t n = numel_of(shape);
  if (dst_strides == contiguous_strides(shape)) {
    parallel_for(n, 1, [&](int64_t lo, int64_t hi) {
      for (int64_t i = lo; i < hi; ++i) dst[i] += src[i];
    });
    return;
  }
  const int64_t r = static_cast<int64_t>(shape.size());
  const int64_t inner = r ? dst_strides[r - 1] : 1;
  for_each_row2(shape, dst_strides, contiguous_strides(shape), [&](int64_t od, int64_t os, int64_t len) {
    for (int64_t i = 0; i < len; ++i) dst[od + i * inner] += src[os + i];
  });
}

Tensor make_view(const Tensor& x, Shape shape, Shape strides, int64_t offset) {
  auto v = std::make_shared<TensorImpl>();
  v->storage = x.impl().storage;
  v->offset = offset;
  v->shape = std::move(shape);
  v->strides = std::move(strides);
  v->dtype = x.dtype();
  return Tensor(std::move(v));
}

// One node type for all views: backward adds dout into the view of dx with
// the same geometry the forward used (relative to a contiguous input).
struct ViewNode : Node {
  Shape view_strides;  // strides of the output, expressed in the contiguous input's layout
  int64_t view_offset = 0;

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      const Tensor g = dout[0].is_contiguous() ? dout[0] : dout[0].contiguous_copy();
      accumulate_into_view<T>(dinp[0].data<T>() + view_offset, view_strides, g.data<T>(), g.shape());
    });
  }
};

void record_view(OpId id, const Tensor& x, Tensor& out, Shape strides, int64_t offset) {
  if (!needs_grad({&x})) return;
  auto node = record_node<ViewNode>(id, {&x}, out);
  node->view_strides = std::move(strides);
  node->view_offset = offset;
}

Shape resolve_shape(const char* op, const Shape& in, const Shape& shape) {
  Shape out = shape;
  int64_t known = 1, infer = -1;
  for (size_t i = 0; i < out.size(); ++i) {
    if (out[i] == -1) {
      if (infer >= 0) shape_error(op, "only one dim may be -1 in " + shape_str(shape));
      infer = static_cast<int64_t>(i);
    } else if (out[i] < 0) {
      shape_error(op, "negative size in " + shape_str(shape));
    } else {
      known *= out[i];
    }
  }
  const int64_t n = numel_of(in);
  if (infer >= 0) {
    if (known == 0 || n % known != 0)
      shape_error(op, "cannot reshape " + shape_str(in) + " into " + shape_str(shape));
    out[infer] = n / known;
  }
  if (numel_of(out) != n) shape_error(op, "cannot reshape " + shape_str(in) + " into " + shape_str(shape));
  return out;
}

}  // namespace

Tensor permute(const Tensor& x, const std::vector<int64_t>& dims) {
  const int64_t r = x.dim();
  if (static_cast<int64_t>(dims.size()) != r)
    shape_error("permute", "got " + std::to_string(dims.size()) + " dims for shape " + shape_str(x.shape()));
  std::vector<bool> seen(r, false);
  Shape shape(r), strides(r), grad_strides(r);
  const Shape cs = contiguous_strides(x.shape());
  for (int64_t i = 0; i < r; ++i) {
    const int64_t d = wrap_dim("permute", dims[i], r);
    if (seen[d]) shape_error("permute", "repeated dim in permutation of " + shape_str(x.shape()));
    seen[d] = true;
    shape[i] = x.shape()[d];
    strides[i] = x.strides()[d];
    grad_strides[i] = cs[d];
  }
  Tensor out = make_view(x, shape, strides, x.offset());
  record_view(OpId::Permute, x, out, grad_strides, 0);
  return out;
}

Tensor transpose(const Tensor& x, int64_t d0, int64_t d1) {
  std::vector<int64_t> p(x.dim());
  for (int64_t i = 0; i < x.dim(); ++i) p[i] = i;
  std::swap(p[wrap_dim("transpose", d0, x.dim())], p[wrap_dim("transpose", d1, x.dim())]);
  return permute(x, p);
}

Tensor reshape(const Tensor& x, const Shape& shape_in) {
  const Shape shape = resolve_shape("reshape", x.shape(), shape_in);
  Tensor base = x.is_contiguous() ? x : x.contiguous_copy();
  Tensor out = make_view(base, shape, contiguous_strides(shape), base.offset());
  record_view(OpId::Reshape, x, out, contiguous_strides(shape), 0);
  return out;
}

Tensor flatten(const Tensor& x, int64_t start_dim, int64_t end_dim) {
  if (x.dim() == 0) return reshape(x, {1});
  const int64_t s = wrap_dim("flatten", start_dim, x.dim());
  const int64_t e = wrap_dim("flatten", end_dim, x.dim());
  Shape shape;
  for (int64_t i = 0; i < s; ++i) shape.push_back(x.shape()[i]);
  int64_t m = 1;
  for (int64_t i = s; i <= e; ++i) m *= x.shape()[i];
  shape.push_back(m);
  for (int64_t i = e + 1; i < x.dim(); ++i) shape.push_back(x.shape()[i]);
  return reshape(x, shape);
}

Tensor unsqueeze(const Tensor& x, int64_t dim) {
  const int64_t d = wrap_dim("unsqueeze", dim, x.dim() + 1);
  Shape shape = x.shape();
  shape.insert(shape.begin() + d, 1);
  return reshape(x, shape);
}

Tensor squeeze(const Tensor& x, int64_t dim) {
  const int64_t d = wrap_dim("squeeze", dim, x.dim());
  if (x.shape()[d] != 1) shape_error("squeeze", "dim " + std::to_string(dim) + " of " + shape_str(x.shape()) + " is not 1");
  Shape shape = x.shape();
  shape.erase(shape.begin() + d);
  return reshape(x, shape);
}

Tensor narrow(const Tensor& x, int64_t dim, int64_t start, int64_t length) {
  const int64_t d = wrap_dim("narrow", dim, x.dim());
  if (start < 0 || length < 0 || start + length > x.shape()[d])
    shape_error("narrow", "range [" + std::to_string(start) + ", " + std::to_string(start + length) +
                              ") out of bounds for dim " + std::to_string(d) + " of " + shape_str(x.shape()));
  Shape shape = x.shape();
  shape[d] = length;
  Tensor out = make_view(x, shape, x.strides(), x.offset() + start * x.strides()[d]);
  const Shape cs = contiguous_strides(x.shape());
  record_view(OpId::Narrow, x, out, cs, start * cs[d]);
  return out;
}

Tensor expand(const Tensor& x, const Shape& shape_in) {
  if (shape_in.size() < x.shape().size())
    shape_error("expand", "cannot expand " + shape_str(x.shape()) + " to fewer dims " + shape_str(shape_in));
  const int64_t lead = static_cast<int64_t>(shape_in.size() - x.shape().size());
  Shape shape = shape_in, strides(shape_in.size(), 0), grad_strides(shape_in.size(), 0);
  const Shape cs = contiguous_strides(x.shape());
  for (int64_t i = 0; i < static_cast<int64_t>(shape_in.size()); ++i) {
    const int64_t src = i < lead ? 1 : x.shape()[i - lead];
    const int64_t want = shape_in[i] == -1 ? src : shape_in[i];
    if (i < lead && shape_in[i] == -1) shape_error("expand", "-1 for a new leading dim in " + shape_str(shape_in));
    if (src != want && src != 1)
      shape_error("expand", "cannot expand " + shape_str(x.shape()) + " to " + shape_str(shape_in));
    shape[i] = want;
    if (i >= lead && src == want) {
      strides[i] = x.strides()[i - lead];
      grad_strides[i] = cs[i - lead];
    }
  }
  Tensor out = make_view(x, shape, strides, x.offset());
  record_view(OpId::Expand, x, out, grad_strides, 0);
  return out;
}

Tensor contiguous(const Tensor& x) {
  if (x.is_contiguous()) return x;
  Tensor out = x.contiguous_copy();
  record_view(OpId::Contiguous, x, out, contiguous_strides(x.shape()), 0);
  return out;
}

}  // namespace auxft
