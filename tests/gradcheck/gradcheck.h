// The gradient-check harness (STYLE.md R13-R16).
//
// gradcheck(label, f, inputs) runs everything in float64 and checks, for the
// op (or composite) f applied to the leaf tensors `inputs`:
//   1. the analytical Jacobian (our VJPs, one one-hot cotangent per output
//      row) against the numerical one from Ceres' DynamicNumericDiffCostFunction
//      (central differences, relative step 1e-6, or Ridders when asked), entry
//      by entry with |a - n| <= atol + rtol * |n| (torch.autograd.gradcheck's
//      atol 1e-5, rtol 1e-3). Above max_full_elements it switches to fast mode:
//      for random unit u, v it compares v^T J u, the numerical directional
//      derivative again coming from Ceres (a 1-parameter cost function);
//   2. a random Gaussian cotangent v: v^T J analytical vs numerical;
//   3. zero cotangent => zero gradient of the right shape;
//   4. accumulation: gradients pre-filled with random values are added to,
//      not overwritten; outputs are allocated NaN-poisoned so that unwritten
//      entries show;
//   5. reentrancy: two forward+backward runs give bitwise equal gradients;
//   6. the forward under NoGradGuard equals the recorded forward bitwise.
// On failure the result's report holds a Ceres-style table of the worst
// entries (input, row, col, analytical, numerical, abs, rel) with the seed.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/tensor.h"

namespace auxft::testing {

using OpFn = std::function<std::vector<Tensor>(const std::vector<Tensor>&)>;

struct GradcheckOptions {
  double atol = 1e-5;
  double rtol = 1e-3;
  double relative_step = 1e-6;  // Ceres NumericDiffOptions::relative_step_size
  bool ridders = false;         // smooth, ill-conditioned ops only (R14)
  int64_t max_full_elements = 4000;  // outputs*inputs above this: fast mode
  int fast_mode_probes = 4;
};

// The defaults, with full Jacobians allowed up to max_full_elements
// (outputs * inputs) before fast mode: small conv/pool/matmul cases are cheap.
inline GradcheckOptions full_jacobian_options(int64_t max_full_elements) {
  GradcheckOptions o;
  o.max_full_elements = max_full_elements;
  return o;
}

struct GradcheckResult {
  bool ok = true;
  double max_abs_error = 0.0;
  double max_rel_error = 0.0;
  bool fast_mode = false;
  std::string report;  // failures (and a summary line)
};

GradcheckResult gradcheck(const std::string& label, const OpFn& f, const std::vector<Tensor>& inputs,
                          uint64_t seed, const GradcheckOptions& opt = {});

// Convenience for a one-output op.
GradcheckResult gradcheck1(const std::string& label, const std::function<Tensor(const std::vector<Tensor>&)>& f,
                           const std::vector<Tensor>& inputs, uint64_t seed,
                           const GradcheckOptions& opt = {});

// Collects the gradcheck results of one test: each must pass (a gtest
// failure with the report otherwise), and the worst errors are printed once
// at the end so drift shows in the logs:  WorstErrors w{"conv2d_k3s2"}; w.add(gradcheck1(...));
struct WorstErrors {
  const char* name;
  double abs = 0.0, rel = 0.0;
  int runs = 0;
  bool fast = false;
  void add(const GradcheckResult& r);
  void check(const GradcheckResult& r) { add(r); }
  ~WorstErrors();
};

// Records that a test file covers an op from core/ops/ops.def; the coverage
// test fails naming every differentiable op that nobody registered.
struct CoverageRegistrar {
  explicit CoverageRegistrar(const char* op_name);
};
const std::vector<std::string>& covered_ops();

#define AUXFT_GRADCHECK_CONCAT2(a, b) a##b
#define AUXFT_GRADCHECK_CONCAT(a, b) AUXFT_GRADCHECK_CONCAT2(a, b)
#define AUXFT_GRADCHECK_COVERS(op)                                                           \
  static ::auxft::testing::CoverageRegistrar AUXFT_GRADCHECK_CONCAT(auxft_covers_, __LINE__)( \
      op)

// The 8 fixed seeds per op (R15); AUXFT_GRADCHECK_SEED=<n> replays one.
std::vector<uint64_t> gradcheck_seeds();

// Random float64 leaf with requires_grad, N(0,1) unless given bounds.
Tensor rand_leaf(const Shape& shape, uint64_t seed, double lo = 0.0, double hi = 0.0);
// Leaf whose values are a shuffled set of distinct values spaced >= 0.01
// apart (for max-type ops: keeps the input away from ties/kinks).
Tensor distinct_leaf(const Shape& shape, uint64_t seed);
// A random integer in [lo, hi] drawn from seed (for shape sampling).
int64_t rand_int(uint64_t& state, int64_t lo, int64_t hi);

}  // namespace auxft::testing

// gtest assertion helper: EXPECT_GRADCHECK(result)
#define EXPECT_GRADCHECK(expr)                          \
  do {                                                  \
    auto auxft_gc_result = (expr);                      \
    EXPECT_TRUE(auxft_gc_result.ok) << auxft_gc_result.report; \
  } while (0)
