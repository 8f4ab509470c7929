#include "tests/gradcheck/gradcheck.h"

#include <ceres/dynamic_numeric_diff_cost_function.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <numeric>
#include <sstream>

#include "core/allocator.h"
#include "core/autograd/grad_mode.h"
#include "core/autograd/tape.h"
#include "core/random.h"

namespace auxft::testing {

namespace {

// Outputs that carry gradients (floating dtypes).
std::vector<Tensor> float_outputs(const std::vector<Tensor>& outs) {
  std::vector<Tensor> r;
  for (const Tensor& t : outs)
    if (t.defined() && t.dtype() != DType::i64) r.push_back(t);
  return r;
}

int64_t total_numel(const std::vector<Tensor>& ts) {
  int64_t n = 0;
  for (const Tensor& t : ts) n += t.numel();
  return n;
}

// Fresh leaves holding the given values (so every run builds its own graph).
std::vector<Tensor> make_leaves(const std::vector<Tensor>& inputs, bool requires_grad) {
  std::vector<Tensor> leaves;
  for (const Tensor& x : inputs) {
    Tensor c = x.detach().contiguous_copy();
    if (requires_grad) c.requires_grad_(true);
    leaves.push_back(c);
  }
  return leaves;
}

// Forward without recording, flattened into residuals.
struct ForwardFunctor {
  const OpFn* f;
  const std::vector<Tensor>* inputs;
  bool operator()(double const* const* params, double* residuals) const {
    NoGradGuard guard;
    std::vector<Tensor> xs;
    for (size_t i = 0; i < inputs->size(); ++i) {
      Tensor t = Tensor::empty((*inputs)[i].shape(), DType::f64);
      std::memcpy(t.data<double>(), params[i], sizeof(double) * t.numel());
      xs.push_back(t);
    }
    int64_t k = 0;
    for (const Tensor& o : float_outputs((*f)(xs))) {
      Tensor c = o.to(DType::f64);
      std::memcpy(residuals + k, c.data<double>(), sizeof(double) * c.numel());
      k += c.numel();
    }
    return true;
  }
};

// Numerical Jacobian (rows = outputs, cols = all input elements) via Ceres.
std::vector<std::vector<double>> numeric_jacobian(const OpFn& f, const std::vector<Tensor>& inputs,
                                                  int64_t n_out, const GradcheckOptions& opt) {
  ceres::NumericDiffOptions nd;
  nd.relative_step_size = opt.relative_step;
  auto* functor = new ForwardFunctor{&f, &inputs};
  std::unique_ptr<ceres::CostFunction> cost;
  std::vector<std::vector<double>> params(inputs.size());
  std::vector<const double*> pptr;
  for (size_t i = 0; i < inputs.size(); ++i) {
    params[i] = inputs[i].to_vector();
    pptr.push_back(params[i].data());
  }
  auto build = [&](auto* c) {
    for (const Tensor& x : inputs) c->AddParameterBlock(static_cast<int>(x.numel()));
    c->SetNumResiduals(static_cast<int>(n_out));
    cost.reset(c);
  };
  if (opt.ridders)
    build(new ceres::DynamicNumericDiffCostFunction<ForwardFunctor, ceres::RIDDERS>(
        functor, ceres::TAKE_OWNERSHIP, nd));
  else
    build(new ceres::DynamicNumericDiffCostFunction<ForwardFunctor, ceres::CENTRAL>(
        functor, ceres::TAKE_OWNERSHIP, nd));
  std::vector<std::vector<double>> jac(inputs.size());
  std::vector<double*> jptr;
  for (size_t i = 0; i < inputs.size(); ++i) {
    jac[i].assign(static_cast<size_t>(n_out * inputs[i].numel()), 0.0);
    jptr.push_back(jac[i].data());
  }
  std::vector<double> residuals(static_cast<size_t>(n_out));
  cost->Evaluate(pptr.data(), residuals.data(), jptr.data());
  return jac;  // jac[i][row * numel_i + col]
}

// Directional derivative d/dt f(x + t u) at t = 0, flattened, via Ceres.
struct DirectionalFunctor {
  const OpFn* f;
  const std::vector<Tensor>* inputs;
  const std::vector<std::vector<double>>* u;
  bool operator()(double const* const* params, double* residuals) const {
    NoGradGuard guard;
    const double t = params[0][0];
    std::vector<Tensor> xs;
    for (size_t i = 0; i < inputs->size(); ++i) {
      Tensor x = (*inputs)[i].to(DType::f64);
      double* p = x.data<double>();
      for (int64_t j = 0; j < x.numel(); ++j) p[j] += t * (*u)[i][j];
      xs.push_back(x);
    }
    int64_t k = 0;
    for (const Tensor& o : float_outputs((*f)(xs))) {
      Tensor c = o.to(DType::f64);
      std::memcpy(residuals + k, c.data<double>(), sizeof(double) * c.numel());
      k += c.numel();
    }
    return true;
  }
};

std::vector<double> numeric_directional(const OpFn& f, const std::vector<Tensor>& inputs,
                                        const std::vector<std::vector<double>>& u, int64_t n_out,
                                        const GradcheckOptions& opt) {
  ceres::NumericDiffOptions nd;
  // The step is relative to |t| = 0, so Ceres falls back to the absolute step.
  nd.relative_step_size = opt.relative_step;
  auto* functor = new DirectionalFunctor{&f, &inputs, &u};
  std::unique_ptr<ceres::CostFunction> cost;
  auto build = [&](auto* c) {
    c->AddParameterBlock(1);
    c->SetNumResiduals(static_cast<int>(n_out));
    cost.reset(c);
  };
  if (opt.ridders)
    build(new ceres::DynamicNumericDiffCostFunction<DirectionalFunctor, ceres::RIDDERS>(
        functor, ceres::TAKE_OWNERSHIP, nd));
  else
    build(new ceres::DynamicNumericDiffCostFunction<DirectionalFunctor, ceres::CENTRAL>(
        functor, ceres::TAKE_OWNERSHIP, nd));
  double t0 = 0.0;
  const double* pp = &t0;
  std::vector<double> jac(static_cast<size_t>(n_out)), residuals(static_cast<size_t>(n_out));
  double* jp = jac.data();
  cost->Evaluate(&pp, residuals.data(), &jp);
  return jac;
}

// Analytical VJP: returns, per input, the flattened gradient of dot(outputs, v).
// prefill (optional): values put in the leaves' .grad before backward.
std::vector<std::vector<double>> analytic_vjp(const OpFn& f, const std::vector<Tensor>& inputs,
                                              const std::vector<std::vector<double>>& v,
                                              const std::vector<Tensor>* prefill = nullptr,
                                              std::vector<Tensor>* outputs_seen = nullptr) {
  std::vector<Tensor> leaves = make_leaves(inputs, true);
  if (prefill)
    for (size_t i = 0; i < leaves.size(); ++i) leaves[i].set_grad((*prefill)[i].clone());
  std::vector<Tensor> outs = float_outputs(f(leaves));
  if (outputs_seen) *outputs_seen = outs;
  std::vector<Tensor> roots, douts;
  for (size_t k = 0; k < outs.size(); ++k) {
    if (!outs[k].requires_grad()) continue;
    roots.push_back(outs[k]);
    douts.push_back(Tensor::from_vector(v[k], outs[k].shape(), DType::f64));
  }
  if (!roots.empty()) run_backward(roots, douts);
  std::vector<std::vector<double>> g(leaves.size());
  for (size_t i = 0; i < leaves.size(); ++i) {
    Tensor gi = leaves[i].grad();
    if (!gi.defined()) {
      g[i].assign(static_cast<size_t>(leaves[i].numel()), 0.0);
    } else {
      if (gi.shape() != leaves[i].shape()) {
        throw std::runtime_error("gradient of input " + std::to_string(i) + " has shape " +
                                 shape_str(gi.shape()) + ", input has " + shape_str(leaves[i].shape()));
      }
      g[i] = gi.to_vector();
    }
  }
  return g;
}

struct Mismatch {
  size_t input;
  int64_t row, col;
  double analytic, numeric, abs_err, rel_err;
};

std::string describe(const std::vector<Tensor>& inputs) {
  std::ostringstream os;
  for (size_t i = 0; i < inputs.size(); ++i) os << (i ? ", " : "") << shape_str(inputs[i].shape());
  return os.str();
}

}  // namespace

GradcheckResult gradcheck(const std::string& label, const OpFn& f, const std::vector<Tensor>& inputs_in,
                          uint64_t seed, const GradcheckOptions& opt) {
  GradcheckResult res;
  std::ostringstream report;
  std::vector<Tensor> inputs;
  for (const Tensor& x : inputs_in) inputs.push_back(x.detach().to(DType::f64));
  set_allocator_poison(true);
  struct Unpoison { ~Unpoison() { set_allocator_poison(false); } } unpoison;

  // Outputs of a recorded run, and the shape of the flattened residual vector.
  std::vector<Tensor> outs;
  {
    std::vector<Tensor> leaves = make_leaves(inputs, true);
    outs = float_outputs(f(leaves));
  }
  const int64_t n_out = total_numel(outs);
  const int64_t n_in = total_numel(inputs);
  Generator gen(seed * 7919 + 17);
  auto fail = [&](const std::string& what) {
    res.ok = false;
    report << label << " [seed " << seed << ", inputs " << describe(inputs) << "]: " << what << "\n";
  };
  for (const Tensor& o : outs)
    for (double v : o.to_vector())
      if (std::isnan(v)) {
        fail("forward output holds NaN (unwritten entries?)");
        break;
      }

  // 6. NoGrad forward equals the recorded forward, bitwise.
  {
    NoGradGuard guard;
    std::vector<Tensor> plain = float_outputs(f(make_leaves(inputs, false)));
    for (size_t k = 0; k < outs.size() && k < plain.size(); ++k)
      if (plain[k].to_vector() != outs[k].to_vector()) fail("forward under NoGradGuard differs");
  }

  auto check = [&](size_t input, int64_t row, int64_t col, double a, double n,
                   std::vector<Mismatch>& bad) {
    const double abs_err = std::abs(a - n);
    const double rel_err = abs_err / std::max(std::abs(n), 1e-300);
    res.max_abs_error = std::max(res.max_abs_error, abs_err);
    if (std::abs(n) > opt.atol) res.max_rel_error = std::max(res.max_rel_error, rel_err);
    if (!(abs_err <= opt.atol + opt.rtol * std::abs(n))) bad.push_back({input, row, col, a, n, abs_err, rel_err});
  };
  auto print_bad = [&](std::vector<Mismatch>& bad, const std::string& what) {
    if (bad.empty()) return;
    std::sort(bad.begin(), bad.end(), [](auto& x, auto& y) { return x.abs_err > y.abs_err; });
    std::ostringstream t;
    t << what << ": " << bad.size() << " entries out of tolerance (atol " << opt.atol << ", rtol "
      << opt.rtol << "); worst:\n  input  row   col   analytical      numerical       abs_err    rel_err\n";
    for (size_t i = 0; i < std::min<size_t>(bad.size(), 10); ++i) {
      char line[200];
      std::snprintf(line, sizeof line, "  %5zu %5lld %5lld  %+.8e  %+.8e  %.3e  %.3e\n", bad[i].input,
                    static_cast<long long>(bad[i].row), static_cast<long long>(bad[i].col),
                    bad[i].analytic, bad[i].numeric, bad[i].abs_err, bad[i].rel_err);
      t << line;
    }
    fail(t.str());
  };

  auto random_cotangent = [&]() {
    std::vector<std::vector<double>> v;
    for (const Tensor& o : outs) {
      std::vector<double> vi(static_cast<size_t>(o.numel()));
      for (double& x : vi) x = gen.normal();
      v.push_back(vi);
    }
    return v;
  };

  const bool full = n_out * n_in <= opt.max_full_elements;
  res.fast_mode = !full;
  if (full) {
    // 1. Full Jacobians, row by row (one-hot cotangents).
    auto num = numeric_jacobian(f, inputs, n_out, opt);
    std::vector<Mismatch> bad;
    for (int64_t row = 0; row < n_out; ++row) {
      std::vector<std::vector<double>> v;
      int64_t base = 0;
      for (const Tensor& o : outs) {
        std::vector<double> vi(static_cast<size_t>(o.numel()), 0.0);
        if (row >= base && row < base + o.numel()) vi[row - base] = 1.0;
        base += o.numel();
        v.push_back(vi);
      }
      auto ana = analytic_vjp(f, inputs, v);
      for (size_t i = 0; i < inputs.size(); ++i)
        for (int64_t col = 0; col < inputs[i].numel(); ++col)
          check(i, row, col, ana[i][col], num[i][row * inputs[i].numel() + col], bad);
    }
    print_bad(bad, "Jacobian");
    // 2. Random Gaussian cotangent against v^T J_numeric.
    auto v = random_cotangent();
    std::vector<double> vflat;
    for (auto& vi : v) vflat.insert(vflat.end(), vi.begin(), vi.end());
    auto ana = analytic_vjp(f, inputs, v);
    std::vector<Mismatch> bad2;
    for (size_t i = 0; i < inputs.size(); ++i)
      for (int64_t col = 0; col < inputs[i].numel(); ++col) {
        double n = 0.0;
        for (int64_t row = 0; row < n_out; ++row) n += vflat[row] * num[i][row * inputs[i].numel() + col];
        check(i, -1, col, ana[i][col], n, bad2);
      }
    print_bad(bad2, "random-cotangent VJP");
  } else {
    // 1'. Fast mode: v^T J u for random unit u, Gaussian v.
    std::vector<Mismatch> bad;
    for (int probe = 0; probe < opt.fast_mode_probes; ++probe) {
      std::vector<std::vector<double>> u;
      double norm = 0.0;
      for (const Tensor& x : inputs) {
        std::vector<double> ui(static_cast<size_t>(x.numel()));
        for (double& e : ui) {
          e = gen.normal();
          norm += e * e;
        }
        u.push_back(ui);
      }
      norm = std::sqrt(norm);
      for (auto& ui : u)
        for (double& e : ui) e /= norm;
      auto v = random_cotangent();
      auto ju = numeric_directional(f, inputs, u, n_out, opt);
      double numeric = 0.0;
      int64_t k = 0;
      for (auto& vi : v)
        for (double e : vi) numeric += e * ju[k++];
      auto ana = analytic_vjp(f, inputs, v);
      double analytic = 0.0;
      for (size_t i = 0; i < inputs.size(); ++i)
        for (size_t j = 0; j < ana[i].size(); ++j) analytic += ana[i][j] * u[i][j];
      check(0, probe, -1, analytic, numeric, bad);
    }
    print_bad(bad, "fast-mode v^T J u");
  }

  // 3. Zero cotangent => zero gradients of the right shape.
  {
    std::vector<std::vector<double>> zero;
    for (const Tensor& o : outs) zero.emplace_back(static_cast<size_t>(o.numel()), 0.0);
    auto g = analytic_vjp(f, inputs, zero);
    for (auto& gi : g)
      for (double e : gi)
        if (e != 0.0) {
          fail("zero cotangent gave a non-zero gradient");
          break;
        }
  }

  // 4. Accumulation into pre-filled gradients, and 5. reentrancy.
  {
    auto v = random_cotangent();
    std::vector<Tensor> prefill;
    for (const Tensor& x : inputs) prefill.push_back(Tensor::randn(x.shape(), gen, DType::f64));
    auto plain = analytic_vjp(f, inputs, v);
    auto again = analytic_vjp(f, inputs, v);
    if (plain != again) fail("two identical backward passes differ (non-deterministic backward)");
    auto acc = analytic_vjp(f, inputs, v, &prefill);
    for (size_t i = 0; i < inputs.size(); ++i) {
      std::vector<double> p = prefill[i].to_vector();
      for (size_t j = 0; j < p.size(); ++j)
        if (std::abs((acc[i][j] - p[j]) - plain[i][j]) > 1e-10 * (1.0 + std::abs(p[j]) + std::abs(plain[i][j]))) {
          fail("gradient was not accumulated into a pre-filled .grad (input " + std::to_string(i) + ")");
          break;
        }
    }
  }

  char summary[200];
  std::snprintf(summary, sizeof summary, "%s: %s, max abs err %.2e, max rel err %.2e%s\n", label.c_str(),
                res.ok ? "ok" : "FAILED", res.max_abs_error, res.max_rel_error,
                res.fast_mode ? " (fast mode)" : "");
  report << summary;
  res.report = report.str();
  return res;
}

GradcheckResult gradcheck1(const std::string& label, const std::function<Tensor(const std::vector<Tensor>&)>& f,
                           const std::vector<Tensor>& inputs, uint64_t seed, const GradcheckOptions& opt) {
  OpFn g = [&f](const std::vector<Tensor>& xs) { return std::vector<Tensor>{f(xs)}; };
  return gradcheck(label, g, inputs, seed, opt);
}

void WorstErrors::add(const GradcheckResult& r) {
  EXPECT_TRUE(r.ok) << r.report;
  abs = std::max(abs, r.max_abs_error);
  rel = std::max(rel, r.max_rel_error);
  fast = fast || r.fast_mode;
  ++runs;
}

WorstErrors::~WorstErrors() {
  std::printf("[gradcheck] %s: %d runs, max abs err %.2e, max rel err %.2e%s\n", name, runs, abs, rel,
              fast ? " (fast mode)" : "");
}

namespace {
std::vector<std::string>& coverage_list() {
  static std::vector<std::string> list;
  return list;
}
}  // namespace

CoverageRegistrar::CoverageRegistrar(const char* op_name) { coverage_list().push_back(op_name); }
const std::vector<std::string>& covered_ops() { return coverage_list(); }

std::vector<uint64_t> gradcheck_seeds() {
  if (const char* s = std::getenv("AUXFT_GRADCHECK_SEED")) return {std::strtoull(s, nullptr, 10)};
  return {1, 2, 3, 4, 5, 6, 7, 8};
}

Tensor rand_leaf(const Shape& shape, uint64_t seed, double lo, double hi) {
  Generator gen(seed);
  Tensor t = (lo == 0.0 && hi == 0.0) ? Tensor::randn(shape, gen, DType::f64)
                                       : Tensor::rand(shape, gen, lo, hi, DType::f64);
  return t;
}

Tensor distinct_leaf(const Shape& shape, uint64_t seed) {
  Generator gen(seed);
  const int64_t n = numel_of(shape);
  std::vector<double> v(static_cast<size_t>(n));
  for (int64_t i = 0; i < n; ++i) v[i] = 0.01 * static_cast<double>(i) - 0.005 * static_cast<double>(n);
  for (int64_t i = n - 1; i > 0; --i) std::swap(v[i], v[gen.randint(static_cast<uint64_t>(i + 1))]);
  return Tensor::from_vector(v, shape, DType::f64);
}

int64_t rand_int(uint64_t& state, int64_t lo, int64_t hi) {
  state = state * 6364136223846793005ULL + 1442695040888963407ULL;
  return lo + static_cast<int64_t>((state >> 33) % static_cast<uint64_t>(hi - lo + 1));
}

}  // namespace auxft::testing
