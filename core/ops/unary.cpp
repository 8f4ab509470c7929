// Elementwise unary ops (derivatives.yaml style, y = op(x), g = dout):
//
//   neg(x)           y = -x                 x: dx += -g                         saves: -
//   add_scalar(x,s)  y = x + s              x: dx += g                          saves: -
//   mul_scalar(x,s)  y = x * s              x: dx += g * s                      saves: -
//   pow(x,p)         y = x^p                x: dx += g * p * x^(p-1)  (0 if p=0) saves: x
//   exp(x)           y = e^x                x: dx += g * y                      saves: y
//   log(x)           y = ln x               x: dx += g / x                      saves: x
//   sqrt(x)          y = sqrt x             x: dx += g / (2 y)                  saves: y
//   abs(x)           y = |x|                x: dx += g * sign(x), 0 at x = 0     saves: x
//   clamp(x,lo,hi)   y = min(max(x,lo),hi)  x: dx += g * [lo <= x <= hi]        saves: x
//   tanh(x)          y = tanh x             x: dx += g * (1 - y^2)              saves: y
//
// Shapes: x (any), out (x's shape, contiguous). Outputs are saved detached
// (out.detach(): same storage, no grad_fn), so a node never owns itself.
// log/sqrt of negative numbers give NaN, as torch; pow with a non-integer
// exponent refuses x <= 0 instead (its gradient would be NaN/inf there).
#include <cmath>
#include <sstream>

#include "core/autograd/tape.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"

namespace auxft {
namespace {

// One node type serves all ten ops: the kind selects the forward and backward
// lambdas. The switch on it sits outside the loops, so every inner loop is a
// flat, branch-free map that the compiler can vectorise.
enum class UnaryKind { neg, add_scalar, mul_scalar, pow, exp, log, sqrt, abs, clamp, tanh };

// Scalar parameters of the op (only the ones its kind uses are read).
struct UnaryParams {
  double s = 0.0;                  // add_scalar / mul_scalar
  double p = 1.0;                  // pow exponent
  double lo = 0.0, hi = 0.0;       // clamp bounds
};

// What backward reads: nothing, the input, or the output. The output is
// preferred where the VJP is cheap in it (exp, sqrt, tanh): it avoids
// recomputing the function in backward.
enum class Saved { none, input, output };

Saved saved_of(UnaryKind k) {
  switch (k) {
    case UnaryKind::pow:
    case UnaryKind::log:
    case UnaryKind::abs:
    case UnaryKind::clamp: return Saved::input;
    case UnaryKind::exp:
    case UnaryKind::sqrt:
    case UnaryKind::tanh: return Saved::output;
    default: return Saved::none;
  }
}

OpId op_of(UnaryKind k) {
  switch (k) {
    case UnaryKind::neg: return OpId::Neg;
    case UnaryKind::add_scalar: return OpId::AddScalar;
    case UnaryKind::mul_scalar: return OpId::MulScalar;
    case UnaryKind::pow: return OpId::Pow;
    case UnaryKind::exp: return OpId::Exp;
    case UnaryKind::log: return OpId::Log;
    case UnaryKind::sqrt: return OpId::Sqrt;
    case UnaryKind::abs: return OpId::Abs;
    case UnaryKind::clamp: return OpId::Clamp;
    case UnaryKind::tanh: return OpId::Tanh;
  }
  return OpId::Neg;
}

// Integer exponents (2.0, -3.0) allow negative bases; anything else needs x > 0.
bool is_integer(double p) { return std::isfinite(p) && std::floor(p) == p; }

// out (n) = f(x (n)), both contiguous. cost: rough work per element, which
// decides whether waking the second thread pays (parallel.h). __restrict:
// out never aliases x (a fresh tensor), so no runtime overlap check is needed.
template <typename T, typename F>
void map_forward(T* __restrict out, const T* __restrict x, int64_t n, int64_t cost, F f) {
  parallel_for(n, cost, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi; ++i) out[i] = f(x[i]);
  });
}

// dx (n) += f(g (n), s (n)), s the saved input or output (or null: f ignores it).
// Each element is written by one thread only: deterministic.
template <typename T, typename F>
void map_backward(T* __restrict dx, const T* __restrict g, const T* __restrict s, int64_t n,
                  int64_t cost, F f) {
  parallel_for(n, cost, [&](int64_t lo, int64_t hi) {
    if (s)
      for (int64_t i = lo; i < hi; ++i) dx[i] += f(g[i], s[i]);
    else
      for (int64_t i = lo; i < hi; ++i) dx[i] += f(g[i], T(0));
  });
}

// x^p, with cheap exact paths for the exponents the models use.
template <typename T>
void pow_forward(T* out, const T* x, int64_t n, double p) {
  if (p == 2.0) return map_forward(out, x, n, 1, [](T v) { return v * v; });
  if (p == 1.0) return map_forward(out, x, n, 1, [](T v) { return v; });
  if (p == 0.5) return map_forward(out, x, n, 4, [](T v) { return std::sqrt(v); });
  if (p == -1.0) return map_forward(out, x, n, 4, [](T v) { return T(1) / v; });
  // Double inside for float too: std::pow(float, double) would round p.
  map_forward(out, x, n, 20, [p](T v) { return static_cast<T>(std::pow(static_cast<double>(v), p)); });
}

// dx += g * p * x^(p-1); p = 0 gives exactly 0 (torch masks it, so 0^-1 never shows).
template <typename T>
void pow_backward(T* dx, const T* g, const T* x, int64_t n, double p) {
  if (p == 0.0) return;
  if (p == 1.0) return map_backward(dx, g, x, n, 1, [](T d, T) { return d; });
  if (p == 2.0) return map_backward(dx, g, x, n, 1, [](T d, T v) { return d * T(2) * v; });
  map_backward(dx, g, x, n, 20, [p](T d, T v) {
    return static_cast<T>(static_cast<double>(d) * p * std::pow(static_cast<double>(v), p - 1.0));
  });
}

// out (n) = op(x (n)), per the table at the top.
template <typename T>
void unary_forward(UnaryKind k, const UnaryParams& prm, T* out, const T* x, int64_t n) {
  const T s = static_cast<T>(prm.s);
  switch (k) {
    case UnaryKind::neg: return map_forward(out, x, n, 1, [](T v) { return -v; });
    case UnaryKind::add_scalar: return map_forward(out, x, n, 1, [s](T v) { return v + s; });
    case UnaryKind::mul_scalar: return map_forward(out, x, n, 1, [s](T v) { return v * s; });
    case UnaryKind::pow: return pow_forward(out, x, n, prm.p);
    case UnaryKind::exp: return map_forward(out, x, n, 10, [](T v) { return std::exp(v); });
    case UnaryKind::log: return map_forward(out, x, n, 10, [](T v) { return std::log(v); });
    case UnaryKind::sqrt: return map_forward(out, x, n, 4, [](T v) { return std::sqrt(v); });
    case UnaryKind::abs: return map_forward(out, x, n, 1, [](T v) { return std::abs(v); });
    case UnaryKind::clamp: {
      const T lo = static_cast<T>(prm.lo), hi = static_cast<T>(prm.hi);
      // Written with comparisons (not std::min/max) so that NaN passes through, as torch.
      return map_forward(out, x, n, 1, [lo, hi](T v) { return v < lo ? lo : (v > hi ? hi : v); });
    }
    case UnaryKind::tanh: return map_forward(out, x, n, 10, [](T v) { return std::tanh(v); });
  }
}

// dx (n) += VJP of g (n), per the table at the top.
// sv: the saved tensor's data (input or output per saved_of), or null.
template <typename T>
void unary_backward(UnaryKind k, const UnaryParams& prm, T* dx, const T* g, const T* sv, int64_t n) {
  const T s = static_cast<T>(prm.s);
  switch (k) {
    case UnaryKind::neg: return map_backward(dx, g, sv, n, 1, [](T d, T) { return -d; });
    case UnaryKind::add_scalar: return map_backward(dx, g, sv, n, 1, [](T d, T) { return d; });
    case UnaryKind::mul_scalar: return map_backward(dx, g, sv, n, 1, [s](T d, T) { return d * s; });
    case UnaryKind::pow: return pow_backward(dx, g, sv, n, prm.p);
    case UnaryKind::exp: return map_backward(dx, g, sv, n, 1, [](T d, T y) { return d * y; });
    case UnaryKind::log: return map_backward(dx, g, sv, n, 1, [](T d, T x) { return d / x; });
    case UnaryKind::sqrt: return map_backward(dx, g, sv, n, 1, [](T d, T y) { return d / (T(2) * y); });
    case UnaryKind::abs:
      return map_backward(dx, g, sv, n, 1, [](T d, T x) {
        return x > T(0) ? d : (x < T(0) ? -d : T(0));
      });
    case UnaryKind::clamp: {
      const T lo = static_cast<T>(prm.lo), hi = static_cast<T>(prm.hi);
      // Inclusive at both bounds (torch's clamp_backward): x == lo passes the gradient.
      return map_backward(dx, g, sv, n, 1, [lo, hi](T d, T x) { return x >= lo && x <= hi ? d : T(0); });
    }
    case UnaryKind::tanh: return map_backward(dx, g, sv, n, 1, [](T d, T y) { return d * (T(1) - y * y); });
  }
}

struct UnaryNode : Node {
  UnaryKind kind = UnaryKind::neg;
  UnaryParams prm;
  Tensor saved;  // contiguous input or detached output, per saved_of(kind)

  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    if (!dinp[0].defined()) return;
    dispatch_float(name(), dout[0].dtype(), [&](auto tag) {
      using T = decltype(tag);
      const T* sv = saved.defined() ? saved.data<T>() : nullptr;
      unary_backward<T>(kind, prm, dinp[0].data<T>(), dout[0].data<T>(), sv, dout[0].numel());
    });
  }
  void release_saved() override { saved = Tensor(); }
};

// pow with a non-integer exponent is only defined (and differentiable) for x > 0.
template <typename T>
void check_pow_domain(const T* x, int64_t n, double p, const Shape& shape) {
  for (int64_t i = 0; i < n; ++i)
    if (x[i] <= T(0)) {
      std::ostringstream os;
      os << "non-integer exponent " << p << " needs x > 0, but x[" << i << "] = " << x[i]
         << " in a tensor of shape " << shape_str(shape);
      shape_error("pow", os.str());
    }
}

// The glue shared by all ten ops: contiguous input, forward kernel, then a
// node (only when grad mode is on and x requires grad) with what backward reads.
Tensor unary_op(UnaryKind kind, const Tensor& x_in, const UnaryParams& prm = {}) {
  const OpId id = op_of(kind);
  const char* op = op_name(id);
  const Tensor x = x_in.is_contiguous() ? x_in : x_in.contiguous_copy();
  Tensor out = Tensor::empty(x.shape(), x.dtype());
  const int64_t n = x.numel();
  dispatch_float(op, x.dtype(), [&](auto tag) {
    using T = decltype(tag);
    if (kind == UnaryKind::pow && !is_integer(prm.p)) check_pow_domain<T>(x.data<T>(), n, prm.p, x.shape());
    unary_forward<T>(kind, prm, out.data<T>(), x.data<T>(), n);
  });
  if (needs_grad({&x_in})) {
    auto node = record_node<UnaryNode>(id, {&x_in}, out);
    node->kind = kind;
    node->prm = prm;
    const Saved s = saved_of(kind);
    if (kind == UnaryKind::pow && prm.p == 0.0) return out;  // gradient is 0: nothing to keep
    if (s == Saved::input) node->saved = x.detach();
    if (s == Saved::output) node->saved = out.detach();
  }
  return out;
}

}  // namespace

Tensor neg(const Tensor& x) { return unary_op(UnaryKind::neg, x); }

Tensor add_scalar(const Tensor& x, double s) {
  UnaryParams prm;
  prm.s = s;
  return unary_op(UnaryKind::add_scalar, x, prm);
}

Tensor mul_scalar(const Tensor& x, double s) {
  UnaryParams prm;
  prm.s = s;
  return unary_op(UnaryKind::mul_scalar, x, prm);
}

Tensor pow(const Tensor& x, double p) {
  if (std::isnan(p)) shape_error("pow", "exponent is NaN (input shape " + shape_str(x.shape()) + ")");
  UnaryParams prm;
  prm.p = p;
  return unary_op(UnaryKind::pow, x, prm);
}

Tensor exp(const Tensor& x) { return unary_op(UnaryKind::exp, x); }
Tensor log(const Tensor& x) { return unary_op(UnaryKind::log, x); }
Tensor sqrt(const Tensor& x) { return unary_op(UnaryKind::sqrt, x); }
Tensor abs(const Tensor& x) { return unary_op(UnaryKind::abs, x); }
Tensor tanh(const Tensor& x) { return unary_op(UnaryKind::tanh, x); }

Tensor clamp(const Tensor& x, double lo, double hi) {
  if (std::isnan(lo) || std::isnan(hi) || lo > hi) {
    std::ostringstream os;
    os << "bounds [" << lo << ", " << hi << "] are not an interval (input shape " << shape_str(x.shape())
       << ")";
    shape_error("clamp", os.str());
  }
  UnaryParams prm;
  prm.lo = lo;
  prm.hi = hi;
  return unary_op(UnaryKind::clamp, x, prm);
}

}  // namespace auxft
