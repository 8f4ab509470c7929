// Gradient checks: interpolate_area, interpolate_bilinear, interpolate_bicubic
// (both align_corners), full Jacobians on small odd sizes (up, down, equal,
// 1 -> n, n -> 1, mixed per axis) and fast mode on the Translator's real
// factors 84 -> 48 (area), 42 -> 48 (bilinear), 21 -> 48 (bicubic) and
// DINOv2's 37 -> 48. The ops are linear, so the numerical Jacobian is exact up
// to rounding: any error is a wrong tap, weight or adjoint.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>

#include "core/autograd/tape.h"
#include "core/ops/interpolate_separable.h"
#include "core/ops/ops.h"
#include "tests/gradcheck/gradcheck.h"

namespace auxft {
namespace {
using testing::gradcheck1;
using testing::rand_leaf;

AUXFT_GRADCHECK_COVERS("interpolate_area");
AUXFT_GRADCHECK_COVERS("interpolate_bilinear");
AUXFT_GRADCHECK_COVERS("interpolate_bicubic");

struct Case {
  Shape in;
  std::array<int64_t, 2> size;
};

// One case per seed: down (5x7 -> 3x4), up (3x3 -> 8x5), equal (7 -> 7),
// 1 -> 4 and 4 -> 1, mixed axes, non-integer factors, N and C > 1.
const std::vector<Case> kSmall = {
    {{1, 1, 5, 7}, {3, 4}}, {{1, 2, 3, 3}, {8, 5}}, {{2, 1, 7, 7}, {7, 7}}, {{1, 2, 1, 4}, {4, 1}},
    {{2, 1, 4, 1}, {1, 4}}, {{1, 3, 6, 5}, {4, 9}}, {{3, 1, 2, 7}, {5, 3}}, {{1, 1, 9, 4}, {5, 6}},
};

enum class Mode { area, bilinear, bicubic };

Tensor apply(Mode m, const Tensor& x, std::array<int64_t, 2> size, bool align_corners) {
  switch (m) {
    case Mode::area: return interpolate_area(x, size);
    case Mode::bilinear: return interpolate_bilinear(x, size, align_corners);
    case Mode::bicubic: return interpolate_bicubic(x, size, align_corners);
  }
  return Tensor();
}

void check_small(const char* label, Mode m, bool align_corners) {
  double max_abs = 0, max_rel = 0;
  for (uint64_t seed : testing::gradcheck_seeds()) {
    const Case& c = kSmall[seed % kSmall.size()];
    Tensor x = rand_leaf(c.in, seed);
    testing::GradcheckOptions opt;
    opt.max_full_elements = 20000;  // all of kSmall gets the full Jacobian
    auto r = gradcheck1(label, [&](const std::vector<Tensor>& v) { return apply(m, v[0], c.size, align_corners); },
                        {x}, seed, opt);
    EXPECT_FALSE(r.fast_mode) << label;
    EXPECT_GRADCHECK(r);
    max_abs = std::max(max_abs, r.max_abs_error);
    max_rel = std::max(max_rel, r.max_rel_error);
  }
  std::printf("%s: %zu seeds, full Jacobian, max abs err %.2e, max rel err %.2e\n", label,
              testing::gradcheck_seeds().size(), max_abs, max_rel);
}

// Real factors: one plane or two, fast mode (v^T J u).
void check_real(const char* label, Mode m, bool align_corners, int64_t in, int64_t channels) {
  Tensor x = rand_leaf({1, channels, in, in}, 31 + static_cast<uint64_t>(in));
  auto r = gradcheck1(label, [&](const std::vector<Tensor>& v) { return apply(m, v[0], {48, 48}, align_corners); },
                      {x}, 31);
  EXPECT_TRUE(r.fast_mode) << label;
  std::printf("%s", r.report.c_str());
  EXPECT_GRADCHECK(r);
}

TEST(Gradcheck, interpolate_area) { check_small("interpolate_area", Mode::area, false); }
TEST(Gradcheck, interpolate_area_84_to_48) { check_real("interpolate_area 84->48", Mode::area, false, 84, 2); }

TEST(Gradcheck, interpolate_bilinear_align_corners) {
  check_small("interpolate_bilinear(ac=1)", Mode::bilinear, true);
}
TEST(Gradcheck, interpolate_bilinear_half_pixel) {
  check_small("interpolate_bilinear(ac=0)", Mode::bilinear, false);
}
TEST(Gradcheck, interpolate_bilinear_42_to_48) {
  check_real("interpolate_bilinear(ac=1) 42->48", Mode::bilinear, true, 42, 2);
  check_real("interpolate_bilinear(ac=0) 42->48", Mode::bilinear, false, 42, 1);
}

TEST(Gradcheck, interpolate_bicubic_align_corners) {
  check_small("interpolate_bicubic(ac=1)", Mode::bicubic, true);
}
TEST(Gradcheck, interpolate_bicubic_half_pixel) {
  check_small("interpolate_bicubic(ac=0)", Mode::bicubic, false);
}
TEST(Gradcheck, interpolate_bicubic_21_to_48) {
  check_real("interpolate_bicubic(ac=1) 21->48", Mode::bicubic, true, 21, 2);
  check_real("interpolate_bicubic(ac=0) 21->48", Mode::bicubic, false, 21, 1);
  check_real("interpolate_bicubic(ac=1) 42->48", Mode::bicubic, true, 42, 1);
}

TEST(Gradcheck, interpolate_bicubic_scale_factor_37_to_48) {
  // DINOv2's positional-embedding resize (dinov2.md §4): s = 48.1 / 37.
  Tensor x = rand_leaf({1, 1, 37, 37}, 37);
  const double s = 48.1 / 37.0;
  auto r = gradcheck1("interpolate_bicubic scale_factor 37->48",
                      [&](const std::vector<Tensor>& v) {
                        return interp::interpolate_bicubic_scale_factor(v[0], {s, s}, false);
                      },
                      {x}, 37);
  std::printf("%s", r.report.c_str());
  EXPECT_GRADCHECK(r);
}

TEST(Gradcheck, interpolate_noncontiguous_input) {
  // A permuted (H <-> W) view as input: the op must read it logically.
  Tensor x = rand_leaf({1, 2, 4, 5}, 9);
  for (Mode m : {Mode::area, Mode::bilinear, Mode::bicubic}) {
    EXPECT_GRADCHECK(gradcheck1(
        "interpolate(transposed)",
        [&](const std::vector<Tensor>& v) { return apply(m, transpose(v[0], 2, 3), {3, 7}, false); }, {x}, 9));
  }
}

TEST(Gradcheck, interpolate_dispatcher_records_mode_op) {
  Tensor x = rand_leaf({1, 1, 3, 4}, 3);
  x.requires_grad_();
  EXPECT_STREQ(interpolate(x, {5, 2}, InterpMode::area).grad_fn()->name(), "interpolate_area");
  EXPECT_STREQ(interpolate(x, {5, 2}, InterpMode::bilinear, true).grad_fn()->name(), "interpolate_bilinear");
  EXPECT_STREQ(interpolate(x, {5, 2}, InterpMode::bicubic).grad_fn()->name(), "interpolate_bicubic");
}

// The message names the op and the shapes.
void expect_shape_error(const std::function<void()>& f, const std::string& op, const std::string& shape,
                        const std::string& size) {
  try {
    f();
    FAIL() << "no exception for " << op << " " << shape;
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind(op + ": ", 0), 0u) << msg;
    EXPECT_NE(msg.find(shape), std::string::npos) << msg;
    EXPECT_NE(msg.find(size), std::string::npos) << msg;
  }
}

TEST(ShapeErrors, interpolate_rank_and_size) {
  const Tensor x3 = Tensor::zeros({2, 5, 7});
  const Tensor x4 = Tensor::zeros({1, 2, 5, 7});
  expect_shape_error([&] { interpolate_area(x3, {3, 3}); }, "interpolate_area", "[2, 5, 7]", "[3, 3]");
  expect_shape_error([&] { interpolate_bilinear(x3, {3, 3}, true); }, "interpolate_bilinear", "[2, 5, 7]",
                     "[3, 3]");
  expect_shape_error([&] { interpolate_bicubic(Tensor::zeros({1, 1, 1, 5, 7}), {3, 3}, false); },
                     "interpolate_bicubic", "[1, 1, 1, 5, 7]", "[3, 3]");
  expect_shape_error([&] { interpolate_area(x4, {0, 3}); }, "interpolate_area", "[1, 2, 5, 7]", "[0, 3]");
  expect_shape_error([&] { interpolate_bilinear(x4, {3, -2}, false); }, "interpolate_bilinear", "[1, 2, 5, 7]",
                     "[3, -2]");
  expect_shape_error([&] { interpolate(x4, {-1, 4}, InterpMode::bicubic); }, "interpolate_bicubic",
                     "[1, 2, 5, 7]", "[-1, 4]");
  expect_shape_error([&] { interpolate_area(Tensor::zeros({1, 1, 0, 4}), {2, 2}); }, "interpolate_area",
                     "[1, 1, 0, 4]", "[2, 2]");
  EXPECT_THROW(interpolate_area(Tensor::from_indices({1, 2, 3, 4}, {1, 1, 2, 2}), {1, 1}), std::invalid_argument);
  EXPECT_THROW(interp::interpolate_bicubic_scale_factor(x4, {0.0, 1.0}, false), std::invalid_argument);
}

}  // namespace
}  // namespace auxft
