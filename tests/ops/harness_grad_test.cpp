// The harness itself: a deliberately wrong backward must be caught, and so
// must a backward that overwrites instead of accumulating.
#include <gtest/gtest.h>

#include "core/autograd/tape.h"
#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {

// square(x) with a configurable bug in its VJP.
enum class Bug { none, scaled, overwrite, transposed };
struct BuggySquareNode : Node {
  Tensor x;
  Bug bug = Bug::none;
  void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) override {
    const double* xp = x.data<double>();
    const double* g = dout[0].data<double>();
    double* d = dinp[0].data<double>();
    const int64_t n = x.numel();
    for (int64_t i = 0; i < n; ++i) {
      const int64_t j = bug == Bug::transposed ? n - 1 - i : i;
      const double v = 2.0 * xp[i] * g[j] * (bug == Bug::scaled ? 1.01 : 1.0);
      if (bug == Bug::overwrite) d[i] = v;
      else d[i] += v;
    }
  }
};

Tensor buggy_square(const Tensor& x, Bug bug) {
  Tensor out = Tensor::empty(x.shape(), DType::f64);
  for (int64_t i = 0; i < x.numel(); ++i) out.data<double>()[i] = x.data<double>()[i] * x.data<double>()[i];
  if (needs_grad({&x})) {
    auto n = record_node<BuggySquareNode>(OpId::Mul, {&x}, out);
    n->x = x;
    n->bug = bug;
  }
  return out;
}

testing::GradcheckResult run(Bug bug) {
  return testing::gradcheck1("buggy_square", [bug](const std::vector<Tensor>& v) { return buggy_square(v[0], bug); },
                             {testing::rand_leaf({3, 4}, 3)}, 3);
}

TEST(GradcheckHarness, correct_backward_passes) { EXPECT_TRUE(run(Bug::none).ok) << run(Bug::none).report; }
TEST(GradcheckHarness, scaled_backward_is_caught) { EXPECT_FALSE(run(Bug::scaled).ok); }
TEST(GradcheckHarness, overwriting_backward_is_caught) { EXPECT_FALSE(run(Bug::overwrite).ok); }
TEST(GradcheckHarness, permuted_backward_is_caught) { EXPECT_FALSE(run(Bug::transposed).ok); }

TEST(GradcheckHarness, fast_mode_catches_scaled_backward) {
  testing::GradcheckOptions opt;
  opt.max_full_elements = 1;  // force fast mode
  auto f = [](const std::vector<Tensor>& v) { return buggy_square(v[0], Bug::scaled); };
  auto r = testing::gradcheck1("buggy_square/fast", f, {testing::rand_leaf({40, 30}, 4)}, 4, opt);
  EXPECT_TRUE(r.fast_mode);
  EXPECT_FALSE(r.ok);
}

}  // namespace
}  // namespace auxft
