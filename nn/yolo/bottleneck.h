// Bottleneck(c1, c2, shortcut, k = (3, 3), e): cv1 = Conv(c1, c_, k0),
// cv2 = Conv(c_, c2, k1) with c_ = int(c2 * e); out = x + cv2(cv1(x)) when
// shortcut and c1 == c2, else cv2(cv1(x)).
//
// No hand-written backward: the shortcut's gradient is the sum of the
// identity path and the cv2 path (the tape accumulates both, R2). Checked by
// tests/nn/modules_grad_test.cpp.
#pragma once

#include <array>
#include <memory>

#include "nn/conv.h"

namespace auxft::nn {

class Bottleneck : public UnaryModule, public FreezableUnary {
 public:
  Bottleneck(int64_t c1, int64_t c2, bool shortcut = true, std::array<int64_t, 2> k = {3, 3}, double e = 0.5,
             Generator* gen = nullptr);
  int emit(frozen::Builder& b, int x) const override;

  std::shared_ptr<Conv> cv1, cv2;
  bool add;  // ultralytics' attribute name: shortcut && c1 == c2

 private:
  Tensor forward_impl(const Tensor& x) override;
};

}  // namespace auxft::nn
