// C2f(c1, c2, n, shortcut): the CSP block of YOLOv8, mirroring ultralytics'
// forward line for line:
//   y = split(cv1(x), [c, c], dim 1)          c = int(0.5 * c2), cv1 = Conv(c1, 2c, 1)
//   y.append(m[i](y[-1])) for i < n           m[i] = Bottleneck(c, c, shortcut, (3,3), e=1)
//   out = cv2(concat(y, dim 1))               cv2 = Conv((2 + n) c, c2, 1)
// Registration order (= state-dict order): cv1, cv2, m.
//
// No hand-written backward. Gradients flow through the tape over: conv2d,
// batch_norm2d, silu (inside Conv), split, concat, add (Bottleneck shortcut).
// The last chunk feeds both the next Bottleneck and the final concat, so its
// gradient is the sum of two contributions. Checked by
// tests/nn/modules_grad_test.cpp.
#pragma once

#include <memory>

#include "nn/yolo/bottleneck.h"

namespace auxft::nn {

class C2f : public UnaryModule, public FreezableUnary {
 public:
  C2f(int64_t c1, int64_t c2, int64_t n = 1, bool shortcut = false, double e = 0.5, Generator* gen = nullptr);
  // The same steps as forward: the split as two slices, one node group per Bottleneck.
  int emit(frozen::Builder& b, int x) const override;

  int64_t c;  // hidden channels
  std::shared_ptr<Conv> cv1, cv2;
  std::shared_ptr<Sequential> m;

 private:
  Tensor forward_impl(const Tensor& x) override;
};

}  // namespace auxft::nn
