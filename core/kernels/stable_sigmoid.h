// The overflow-free sigmoid shared by the silu/sigmoid ops and the fused
// batch_norm_silu: with e = exp(-|x|) in (0, 1], s = 1/(1+e) for x >= 0 and
// e/(1+e) = 1/(1+e^-x) for x < 0, so exp(+|x|) (which overflows in float for
// |x| > 88) is never formed. Float goes through exp_nonpos_f32 (vectorised by
// GCC; glibc's expf is scalar), double keeps std::exp (the gradcheck and
// reference path).
#pragma once

#include <cmath>

#include "core/kernels/exp_f32.h"

namespace auxft {

// exp(-|x|). Overloaded rather than templated so float takes the vector path.
inline float exp_neg_abs(float x) { return exp_nonpos_f32(-std::fabs(x)); }
inline double exp_neg_abs(double x) { return std::exp(-std::fabs(x)); }

template <typename T>
inline T stable_sigmoid(T x) {
  const T e = exp_neg_abs(x);
  const T r = T(1) / (T(1) + e);
  return x >= T(0) ? r : e * r;
}

}  // namespace auxft
