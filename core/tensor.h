// Tensor: an N-d array over a shared Storage, with element strides and an
// element offset, so that reshape / slice / permute can be views.
//
// Contract (see docs/design.md):
//  - Shapes and strides are int64 and count elements, not bytes.
//  - A freshly made tensor is row-major contiguous. Kernels require contiguous
//    inputs; op glue calls contiguous() before a kernel.
//  - dtypes: f32 and f64 for arithmetic (every kernel is templated on the
//    scalar), i64 for index tensors only (gather, index_select).
//  - Tensors are handles: copying a Tensor shares the data. clone() copies it.
//  - A tensor that requires grad and was made by an op holds its grad_fn, the
//    autograd Node that produced it (core/autograd/tape.h).
#pragma once

#include <cstdint>
#include <initializer_list>
#include <memory>
#include <string>
#include <vector>

namespace auxft {

enum class DType : int8_t { f32, f64, i64 };

const char* dtype_name(DType dt);
size_t dtype_size(DType dt);

template <typename T> struct DTypeOf;
template <> struct DTypeOf<float> { static constexpr DType value = DType::f32; };
template <> struct DTypeOf<double> { static constexpr DType value = DType::f64; };
template <> struct DTypeOf<int64_t> { static constexpr DType value = DType::i64; };

using Shape = std::vector<int64_t>;

int64_t numel_of(const Shape& shape);
Shape contiguous_strides(const Shape& shape);
std::string shape_str(const Shape& shape);

// A block of raw memory from the caching allocator (core/allocator.h).
struct Storage {
  explicit Storage(size_t bytes);
  ~Storage();
  Storage(const Storage&) = delete;
  Storage& operator=(const Storage&) = delete;
  void* data = nullptr;
  size_t bytes = 0;
};

struct Node;  // core/autograd/tape.h

// Everything a Tensor handle points at.
struct TensorImpl {
  std::shared_ptr<Storage> storage;
  int64_t offset = 0;  // in elements
  Shape shape;
  Shape strides;  // in elements
  DType dtype = DType::f32;
  bool requires_grad = false;
  // Autograd: the node that produced this tensor (null for leaves and for
  // tensors made without grad), and which of its outputs this is.
  std::shared_ptr<Node> grad_fn;
  int output_nr = 0;
  // Leaves that require grad accumulate their gradient here.
  std::shared_ptr<TensorImpl> grad;
  std::string name;  // optional, e.g. "model.0.conv.weight"; shows in errors and dumps
};

class Generator;

class Tensor {
 public:
  Tensor() = default;
  explicit Tensor(std::shared_ptr<TensorImpl> impl) : impl_(std::move(impl)) {}

  // ---- factories -------------------------------------------------------
  static Tensor empty(const Shape& shape, DType dt = DType::f32);
  static Tensor zeros(const Shape& shape, DType dt = DType::f32);
  static Tensor ones(const Shape& shape, DType dt = DType::f32);
  static Tensor full(const Shape& shape, double value, DType dt = DType::f32);
  // Standard normal / uniform [lo, hi), reproducible for a Generator's seed.
  static Tensor randn(const Shape& shape, Generator& gen, DType dt = DType::f32);
  static Tensor rand(const Shape& shape, Generator& gen, double lo = 0.0, double hi = 1.0,
                     DType dt = DType::f32);
  static Tensor from_vector(const std::vector<double>& values, const Shape& shape,
                            DType dt = DType::f32);
  static Tensor from_indices(const std::vector<int64_t>& values, const Shape& shape);
  static Tensor scalar(double value, DType dt = DType::f32);

  // ---- properties ------------------------------------------------------
  bool defined() const { return impl_ != nullptr; }
  const Shape& shape() const { return impl().shape; }
  const Shape& strides() const { return impl().strides; }
  int64_t dim() const { return static_cast<int64_t>(impl().shape.size()); }
  int64_t size(int64_t d) const;  // negative d counts from the back
  int64_t numel() const { return numel_of(impl().shape); }
  DType dtype() const { return impl().dtype; }
  int64_t offset() const { return impl().offset; }
  bool is_contiguous() const;
  const std::string& name() const { return impl().name; }
  Tensor& set_name(std::string name);

  // Raw element pointer (offset applied). Checks the dtype.
  template <typename T> T* data() const;
  void* raw_data() const;

  // ---- copies and views (not recorded on the tape; see core/ops/ops.h for
  // the differentiable reshape/permute/narrow) -------------------------------
  Tensor clone() const;               // contiguous deep copy, no grad
  Tensor contiguous_copy() const;     // contiguous copy of the data, no grad
  Tensor to(DType dt) const;          // converted copy, no grad
  void copy_(const Tensor& src);      // elementwise copy, same shape, any dtypes
  void fill_(double value);
  void zero_() { fill_(0.0); }
  Tensor view_as_shape(const Shape& shape) const;  // contiguous only; no grad
  Tensor detach() const;              // shares data, no grad_fn, no requires_grad

  // Single-element access, for tests and small host-side logic.
  double item() const;
  double at(const std::vector<int64_t>& index) const;
  std::vector<double> to_vector() const;  // logical order

  // ---- autograd --------------------------------------------------------
  bool requires_grad() const { return impl().requires_grad; }
  Tensor& requires_grad_(bool on = true);
  bool is_leaf() const { return impl().grad_fn == nullptr; }
  const std::shared_ptr<Node>& grad_fn() const { return impl().grad_fn; }
  Tensor grad() const;           // undefined tensor if none accumulated yet
  void zero_grad();              // drops the accumulated gradient
  void set_grad(const Tensor& g);
  // Reverse-mode from this scalar (or with an explicit cotangent of the same shape).
  void backward() const;
  void backward(const Tensor& dout) const;

  TensorImpl& impl() const;
  const std::shared_ptr<TensorImpl>& impl_ptr() const { return impl_; }

 private:
  std::shared_ptr<TensorImpl> impl_;
};

// Throws std::invalid_argument("<op>: <msg>") with the shapes given.
[[noreturn]] void shape_error(const char* op, const std::string& msg);

// Normalises a possibly negative dim against a rank; throws naming op.
int64_t wrap_dim(const char* op, int64_t d, int64_t rank);

// Calls f(T{}) with T the C++ scalar type of a floating dtype.
template <typename F>
decltype(auto) dispatch_float(const char* op, DType dt, F&& f) {
  switch (dt) {
    case DType::f32: return f(float{});
    case DType::f64: return f(double{});
    default: break;
  }
  shape_error(op, std::string("unsupported dtype ") + dtype_name(dt));
}

}  // namespace auxft
