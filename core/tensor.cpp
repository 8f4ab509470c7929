#include "core/tensor.h"

#include <cstring>
#include <sstream>
#include <stdexcept>

#include "core/allocator.h"
#include "core/autograd/tape.h"
#include "core/kernels/strided.h"
#include "core/random.h"

namespace auxft {

const char* dtype_name(DType dt) {
  switch (dt) {
    case DType::f32: return "float32";
    case DType::f64: return "float64";
    case DType::i64: return "int64";
  }
  return "?";
}

size_t dtype_size(DType dt) { return dt == DType::f32 ? 4 : 8; }

int64_t numel_of(const Shape& shape) {
  int64_t n = 1;
  for (int64_t s : shape) n *= s;
  return n;
}

Shape contiguous_strides(const Shape& shape) {
  Shape st(shape.size());
  int64_t acc = 1;
  for (int64_t i = static_cast<int64_t>(shape.size()) - 1; i >= 0; --i) {
    st[i] = acc;
    acc *= std::max<int64_t>(shape[i], 1);
  }
  return st;
}

std::string shape_str(const Shape& shape) {
  std::ostringstream os;
  os << '[';
  for (size_t i = 0; i < shape.size(); ++i) os << (i ? ", " : "") << shape[i];
  os << ']';
  return os.str();
}

void shape_error(const char* op, const std::string& msg) {
  throw std::invalid_argument(std::string(op) + ": " + msg);
}

int64_t wrap_dim(const char* op, int64_t d, int64_t rank) {
  int64_t r = d < 0 ? d + rank : d;
  if (r < 0 || r >= rank)
    shape_error(op, "dim " + std::to_string(d) + " out of range for a tensor of rank " +
                        std::to_string(rank));
  return r;
}

Storage::Storage(size_t n) : data(storage_alloc(n)), bytes(n) {}
Storage::~Storage() { storage_free(data, bytes); }

// ---- factories -------------------------------------------------------------

Tensor Tensor::empty(const Shape& shape, DType dt) {
  for (int64_t s : shape)
    if (s < 0) shape_error("empty", "negative size in shape " + shape_str(shape));
  auto impl = std::make_shared<TensorImpl>();
  impl->storage = std::make_shared<Storage>(static_cast<size_t>(numel_of(shape)) * dtype_size(dt));
  impl->shape = shape;
  impl->strides = contiguous_strides(shape);
  impl->dtype = dt;
  return Tensor(std::move(impl));
}

Tensor Tensor::zeros(const Shape& shape, DType dt) {
  Tensor t = empty(shape, dt);
  std::memset(t.raw_data(), 0, static_cast<size_t>(t.numel()) * dtype_size(dt));
  return t;
}

Tensor Tensor::ones(const Shape& shape, DType dt) { return full(shape, 1.0, dt); }

Tensor Tensor::full(const Shape& shape, double value, DType dt) {
  Tensor t = empty(shape, dt);
  t.fill_(value);
  return t;
}

namespace {
template <typename Draw>
Tensor fill_random(const Shape& shape, DType dt, Draw&& draw) {
  Tensor t = Tensor::empty(shape, dt);
  const int64_t n = t.numel();
  if (dt == DType::f32) {
    float* p = t.data<float>();
    for (int64_t i = 0; i < n; ++i) p[i] = static_cast<float>(draw());
  } else if (dt == DType::f64) {
    double* p = t.data<double>();
    for (int64_t i = 0; i < n; ++i) p[i] = draw();
  } else {
    shape_error("random", "needs a floating dtype");
  }
  return t;
}
}  // namespace

Tensor Tensor::randn(const Shape& shape, Generator& gen, DType dt) {
  return fill_random(shape, dt, [&] { return gen.normal(); });
}

Tensor Tensor::rand(const Shape& shape, Generator& gen, double lo, double hi, DType dt) {
  return fill_random(shape, dt, [&] { return gen.uniform(lo, hi); });
}

Tensor Tensor::from_vector(const std::vector<double>& values, const Shape& shape, DType dt) {
  if (static_cast<int64_t>(values.size()) != numel_of(shape))
    shape_error("from_vector", std::to_string(values.size()) + " values for shape " +
                                   shape_str(shape));
  Tensor t = empty(shape, dt);
  for (size_t i = 0; i < values.size(); ++i) {
    if (dt == DType::f32) t.data<float>()[i] = static_cast<float>(values[i]);
    else if (dt == DType::f64) t.data<double>()[i] = values[i];
    else t.data<int64_t>()[i] = static_cast<int64_t>(values[i]);
  }
  return t;
}

Tensor Tensor::from_indices(const std::vector<int64_t>& values, const Shape& shape) {
  if (static_cast<int64_t>(values.size()) != numel_of(shape))
    shape_error("from_indices", std::to_string(values.size()) + " values for shape " +
                                    shape_str(shape));
  Tensor t = empty(shape, DType::i64);
  if (!values.empty()) std::memcpy(t.raw_data(), values.data(), values.size() * sizeof(int64_t));
  return t;
}

Tensor Tensor::scalar(double value, DType dt) { return full({}, value, dt); }

// ---- properties ------------------------------------------------------------

TensorImpl& Tensor::impl() const {
  if (!impl_) throw std::logic_error("use of an undefined Tensor");
  return *impl_;
}

int64_t Tensor::size(int64_t d) const { return impl().shape[wrap_dim("size", d, dim())]; }

bool Tensor::is_contiguous() const {
  const TensorImpl& t = impl();
  int64_t expect = 1;
  for (int64_t i = static_cast<int64_t>(t.shape.size()) - 1; i >= 0; --i) {
    if (t.shape[i] == 1) continue;
    if (t.strides[i] != expect) return false;
    expect *= t.shape[i];
  }
  return true;
}

Tensor& Tensor::set_name(std::string name) {
  impl().name = std::move(name);
  return *this;
}

template <typename T>
T* Tensor::data() const {
  const TensorImpl& t = impl();
  if (t.dtype != DTypeOf<T>::value)
    throw std::invalid_argument(std::string("data<>: tensor is ") + dtype_name(t.dtype) +
                                ", asked for " + dtype_name(DTypeOf<T>::value));
  return static_cast<T*>(t.storage->data) + t.offset;
}
template float* Tensor::data<float>() const;
template double* Tensor::data<double>() const;
template int64_t* Tensor::data<int64_t>() const;

void* Tensor::raw_data() const {
  const TensorImpl& t = impl();
  return static_cast<char*>(t.storage->data) + t.offset * static_cast<int64_t>(dtype_size(t.dtype));
}

// ---- copies ----------------------------------------------------------------

namespace {

template <typename TD, typename TS>
void copy_strided(const Tensor& dst, const Tensor& src) {
  TD* d = static_cast<TD*>(dst.raw_data());
  const TS* s = static_cast<const TS*>(src.raw_data());
  const Shape& shape = dst.shape();
  const int64_t rank = dst.dim();
  const int64_t sd = rank ? dst.strides()[rank - 1] : 1;
  const int64_t ss = rank ? src.strides()[rank - 1] : 1;
  for_each_row2(shape, dst.strides(), src.strides(), [&](int64_t od, int64_t os, int64_t n) {
    for (int64_t i = 0; i < n; ++i) d[od + i * sd] = static_cast<TD>(s[os + i * ss]);
  });
}

template <typename TD>
void copy_from_any(const Tensor& dst, const Tensor& src) {
  switch (src.dtype()) {
    case DType::f32: copy_strided<TD, float>(dst, src); break;
    case DType::f64: copy_strided<TD, double>(dst, src); break;
    case DType::i64: copy_strided<TD, int64_t>(dst, src); break;
  }
}

}  // namespace

void Tensor::copy_(const Tensor& src) {
  if (src.shape() != shape())
    shape_error("copy_", "source shape " + shape_str(src.shape()) + " vs destination " +
                             shape_str(shape()));
  if (src.dtype() == dtype() && is_contiguous() && src.is_contiguous()) {
    std::memmove(raw_data(), src.raw_data(), static_cast<size_t>(numel()) * dtype_size(dtype()));
    return;
  }
  switch (dtype()) {
    case DType::f32: copy_from_any<float>(*this, src); break;
    case DType::f64: copy_from_any<double>(*this, src); break;
    case DType::i64: copy_from_any<int64_t>(*this, src); break;
  }
}

Tensor Tensor::contiguous_copy() const {
  Tensor out = empty(shape(), dtype());
  out.copy_(*this);
  return out;
}

Tensor Tensor::clone() const { return contiguous_copy(); }

Tensor Tensor::to(DType dt) const {
  Tensor out = empty(shape(), dt);
  out.copy_(*this);
  return out;
}

void Tensor::fill_(double value) {
  Tensor src = empty({}, DType::f64);
  *src.data<double>() = value;
  // Broadcast the scalar with zero strides.
  src.impl().shape = shape();
  src.impl().strides.assign(shape().size(), 0);
  copy_(src);
}

Tensor Tensor::view_as_shape(const Shape& new_shape) const {
  if (!is_contiguous()) shape_error("view_as_shape", "tensor is not contiguous");
  if (numel_of(new_shape) != numel())
    shape_error("view_as_shape", "cannot view " + shape_str(shape()) + " as " +
                                     shape_str(new_shape));
  auto v = std::make_shared<TensorImpl>();
  v->storage = impl().storage;
  v->offset = impl().offset;
  v->shape = new_shape;
  v->strides = contiguous_strides(new_shape);
  v->dtype = impl().dtype;
  return Tensor(std::move(v));
}

Tensor Tensor::detach() const {
  auto v = std::make_shared<TensorImpl>();
  v->storage = impl().storage;
  v->offset = impl().offset;
  v->shape = impl().shape;
  v->strides = impl().strides;
  v->dtype = impl().dtype;
  v->name = impl().name;
  return Tensor(std::move(v));
}

double Tensor::item() const {
  if (numel() != 1) shape_error("item", "tensor of shape " + shape_str(shape()) + " is not one element");
  return at(std::vector<int64_t>(shape().size(), 0));
}

double Tensor::at(const std::vector<int64_t>& index) const {
  if (static_cast<int64_t>(index.size()) != dim())
    shape_error("at", "index of rank " + std::to_string(index.size()) + " for shape " +
                          shape_str(shape()));
  int64_t off = 0;
  for (size_t i = 0; i < index.size(); ++i) {
    if (index[i] < 0 || index[i] >= shape()[i])
      shape_error("at", "index out of range for shape " + shape_str(shape()));
    off += index[i] * strides()[i];
  }
  switch (dtype()) {
    case DType::f32: return static_cast<const float*>(raw_data())[off];
    case DType::f64: return static_cast<const double*>(raw_data())[off];
    case DType::i64: return static_cast<double>(static_cast<const int64_t*>(raw_data())[off]);
  }
  return 0.0;
}

std::vector<double> Tensor::to_vector() const {
  Tensor c = to(DType::f64);
  const double* p = c.data<double>();
  return std::vector<double>(p, p + c.numel());
}

// ---- autograd --------------------------------------------------------------

Tensor& Tensor::requires_grad_(bool on) {
  if (on && dtype() == DType::i64) shape_error("requires_grad_", "int64 tensors cannot require grad");
  if (!is_leaf() && !on)
    throw std::invalid_argument("requires_grad_(false) on a non-leaf tensor: use detach()");
  impl().requires_grad = on;
  return *this;
}

Tensor Tensor::grad() const {
  const auto& g = impl().grad;
  return g ? Tensor(g) : Tensor();
}

void Tensor::zero_grad() { impl().grad.reset(); }

void Tensor::set_grad(const Tensor& g) {
  if (g.defined() && g.shape() != shape())
    shape_error("set_grad", "gradient shape " + shape_str(g.shape()) + " vs tensor " +
                                shape_str(shape()));
  impl().grad = g.defined() ? g.impl_ptr() : nullptr;
}

void Tensor::backward() const {
  if (numel() != 1)
    shape_error("backward", "implicit cotangent needs a scalar output, got shape " +
                                shape_str(shape()));
  run_backward(*this, Tensor::ones(shape(), dtype()));
}

void Tensor::backward(const Tensor& dout) const { run_backward(*this, dout); }

}  // namespace auxft
