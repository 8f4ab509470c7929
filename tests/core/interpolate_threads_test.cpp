// interpolate_area / _bilinear / _bicubic run their forward and backward over
// the (n, c) planes in parallel (interpolate_separable.cpp). Each plane is
// reduced by one thread in a fixed order, so the outputs and the input
// gradients must be bitwise the same for 1, 2 and 3 threads, and equal to
// the previous serial kernel (copied below: a gather / scatter column pass;
// the kernel now runs that pass on the transposed plane when it has 8 rows
// or more, and must still match it bit for bit).
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstring>
#include <string>
#include <vector>

#include "core/kernels/parallel.h"
#include "core/ops/interpolate_separable.h"
#include "core/ops/ops.h"
#include "core/random.h"

namespace auxft {
namespace {

enum class Mode { area, bilinear, bicubic };

Tensor apply(Mode m, const Tensor& x, std::array<int64_t, 2> size) {
  switch (m) {
    case Mode::area: return interpolate_area(x, size);
    case Mode::bilinear: return interpolate_bilinear(x, size, true);
    case Mode::bicubic: return interpolate_bicubic(x, size, true);
  }
  return Tensor();
}

interp::AxisTable table(Mode m, int64_t in, int64_t out) {
  switch (m) {
    case Mode::area: return interp::area_table(in, out);
    case Mode::bilinear: return interp::linear_table(in, out, true);
    case Mode::bicubic: return interp::cubic_table(in, out, true);
  }
  return {};
}

// ---- the previous serial kernel ---------------------------------------------
// The loops of interpolate_separable.cpp as they were before the column pass
// went through the transposed plane (git 169ee5c), copied verbatim, so that
// the compiler treats each sum the same way (which products it fuses into
// FMAs depends on the loop shape): one plane at a time, no threads.
struct OldTaps {
  const int64_t* index;
  const int32_t* count;
  std::vector<float> weight;
  int64_t taps;
  explicit OldTaps(const interp::AxisTable& t)
      : index(t.index.data()), count(t.count.data()), weight(t.weight.begin(), t.weight.end()), taps(t.taps) {}
};
void old_rows_apply(float* out, const float* in, const OldTaps& t, int64_t n_out, int64_t L) {
  for (int64_t o = 0; o < n_out; ++o) {
    const int64_t* idx = t.index + o * t.taps;
    const float* w = t.weight.data() + o * t.taps;
    float* orow = out + o * L;
    const float* i0 = in + idx[0] * L;
    for (int64_t l = 0; l < L; ++l) orow[l] = w[0] * i0[l];
    for (int32_t a = 1; a < t.count[o]; ++a) {
      const float* ia = in + idx[a] * L;
      const float wa = w[a];
      for (int64_t l = 0; l < L; ++l) orow[l] += wa * ia[l];
    }
  }
}
void old_rows_adjoint(float* din, const float* dout, const OldTaps& t, int64_t n_out, int64_t L) {
  for (int64_t o = 0; o < n_out; ++o) {
    const int64_t* idx = t.index + o * t.taps;
    const float* w = t.weight.data() + o * t.taps;
    const float* g = dout + o * L;
    for (int32_t a = 0; a < t.count[o]; ++a) {
      float* d = din + idx[a] * L;
      const float wa = w[a];
      for (int64_t l = 0; l < L; ++l) d[l] += wa * g[l];
    }
  }
}
void old_cols_apply(float* out, const float* in, const OldTaps& t, int64_t R, int64_t W, int64_t OW) {
  for (int64_t r = 0; r < R; ++r) {
    const float* ir = in + r * W;
    float* orow = out + r * OW;
    for (int64_t o = 0; o < OW; ++o) {
      const int64_t* idx = t.index + o * t.taps;
      const float* w = t.weight.data() + o * t.taps;
      float acc = w[0] * ir[idx[0]];
      for (int32_t b = 1; b < t.count[o]; ++b) acc += w[b] * ir[idx[b]];
      orow[o] = acc;
    }
  }
}
void old_cols_adjoint(float* din, const float* dout, const OldTaps& t, int64_t R, int64_t W, int64_t OW) {
  for (int64_t r = 0; r < R; ++r) {
    const float* g = dout + r * OW;
    float* d = din + r * W;
    for (int64_t o = 0; o < OW; ++o) {
      const int64_t* idx = t.index + o * t.taps;
      const float* w = t.weight.data() + o * t.taps;
      for (int32_t b = 0; b < t.count[o]; ++b) d[idx[b]] += w[b] * g[o];
    }
  }
}

// Both directions over all planes; the column pass runs first when H <= OH.
struct OldKernel {
  interp::AxisTable rt, ct;
  OldTaps rows, cols;
  int64_t H, W, OH, OW;
  bool cfirst;
  OldKernel(Mode m, int64_t h, int64_t w, int64_t oh, int64_t ow)
      : rt(table(m, h, oh)), ct(table(m, w, ow)), rows(rt), cols(ct), H(h), W(w), OH(oh), OW(ow), cfirst(h <= oh) {}

  std::vector<float> forward(int64_t planes, const std::vector<float>& x) const {
    std::vector<float> out(static_cast<size_t>(planes * OH * OW));
    std::vector<float> tmp(static_cast<size_t>(cfirst ? H * OW : OH * W));
    for (int64_t p = 0; p < planes; ++p) {
      const float* xp = x.data() + p * H * W;
      float* op = out.data() + p * OH * OW;
      if (cfirst) {
        old_cols_apply(tmp.data(), xp, cols, H, W, OW);
        old_rows_apply(op, tmp.data(), rows, OH, OW);
      } else {
        old_rows_apply(tmp.data(), xp, rows, OH, W);
        old_cols_apply(op, tmp.data(), cols, OH, W, OW);
      }
    }
    return out;
  }
  std::vector<float> backward(int64_t planes, const std::vector<float>& g) const {
    std::vector<float> din(static_cast<size_t>(planes * H * W), 0.0f);
    std::vector<float> dtmp(static_cast<size_t>(cfirst ? H * OW : OH * W));
    for (int64_t p = 0; p < planes; ++p) {
      const float* gp = g.data() + p * OH * OW;
      float* dp = din.data() + p * H * W;
      std::fill(dtmp.begin(), dtmp.end(), 0.0f);
      if (cfirst) {
        old_rows_adjoint(dtmp.data(), gp, rows, OH, OW);
        old_cols_adjoint(dp, dtmp.data(), cols, H, W, OW);
      } else {
        old_cols_adjoint(dtmp.data(), gp, cols, OH, W, OW);
        old_rows_adjoint(dp, dtmp.data(), rows, OH, W);
      }
    }
    return din;
  }
};

std::vector<float> floats(const Tensor& t) { return {t.data<float>(), t.data<float>() + t.numel()}; }

struct Result {
  std::vector<float> out, grad;
};

Result run(Mode m, const Shape& in, std::array<int64_t, 2> size, int threads) {
  set_num_threads(threads);
  Generator gen(11);
  Tensor x = Tensor::randn(in, gen);
  x.requires_grad_();
  Tensor g = Tensor::randn({in[0], in[1], size[0], size[1]}, gen);
  Tensor y = apply(m, x, size);
  y.backward(g);
  Result r;
  r.out = floats(y);
  r.grad = floats(x.grad());
  return r;
}

bool bitwise_equal(const std::vector<float>& a, const std::vector<float>& b) {
  return a.size() == b.size() && std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

void check(Mode m, const Shape& in, std::array<int64_t, 2> size) {
  SCOPED_TRACE(shape_str(in) + " -> " + std::to_string(size[0]) + "x" + std::to_string(size[1]));
  const int saved = num_threads();
  const Result one = run(m, in, size, 1);
  // The input and upstream gradient of run(), regenerated for the old kernel.
  Generator gen(11);
  const Tensor x = Tensor::randn(in, gen);
  const Tensor g = Tensor::randn({in[0], in[1], size[0], size[1]}, gen);
  const OldKernel old(m, in[2], in[3], size[0], size[1]);
  const int64_t planes = in[0] * in[1];
  EXPECT_TRUE(bitwise_equal(one.out, old.forward(planes, floats(x))))
      << "1 thread vs the previous serial forward";
  EXPECT_TRUE(bitwise_equal(one.grad, old.backward(planes, floats(g))))
      << "1 thread vs the previous serial backward";
  for (int threads : {2, 3}) {
    const Result r = run(m, in, size, threads);
    EXPECT_TRUE(bitwise_equal(r.out, one.out)) << threads << " threads: forward differs from 1 thread";
    EXPECT_TRUE(bitwise_equal(r.grad, one.grad)) << threads << " threads: backward differs from 1 thread";
  }
  set_num_threads(saved);
}

// B=3, C=5 is below the kernels' threading threshold (~64k element-ops) for
// some modes, so each shape also runs with C=29, which is above it for all.
const std::vector<std::pair<Shape, std::array<int64_t, 2>>> kCases = {
    {{3, 5, 13, 11}, {16, 16}}, {{3, 5, 48, 48}, {16, 16}},   // up, down
    {{3, 29, 13, 11}, {16, 16}}, {{3, 29, 48, 48}, {16, 16}},
    {{3, 29, 21, 21}, {48, 48}}, {{2, 7, 84, 84}, {48, 48}},  // Translator factors
    // scratch planes of < 8 rows (scalar column pass), and 9 rows (transposed)
    {{3, 29, 4, 37}, {6, 50}}, {{3, 29, 37, 9}, {5, 3}}, {{3, 29, 37, 3}, {5, 3}}, {{3, 29, 37, 9}, {9, 3}},
};

TEST(InterpolateThreads, area_bitwise_for_any_thread_count) {
  for (const auto& [in, size] : kCases) check(Mode::area, in, size);
}
TEST(InterpolateThreads, bilinear_bitwise_for_any_thread_count) {
  for (const auto& [in, size] : kCases) check(Mode::bilinear, in, size);
}
TEST(InterpolateThreads, bicubic_bitwise_for_any_thread_count) {
  for (const auto& [in, size] : kCases) check(Mode::bicubic, in, size);
}

}  // namespace
}  // namespace auxft
