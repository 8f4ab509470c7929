// SPPF(c1, c2, k = 5): spatial pyramid pooling, fast.
//   x = cv1(x)                              cv1 = Conv(c1, c_, 1), c_ = c1 / 2
//   y1 = mp(x), y2 = mp(y1), y3 = mp(y2)    mp = max_pool2d(k, stride 1, pad k/2, -inf padding)
//   out = cv2(concat[x, y1, y2, y3])        cv2 = Conv(4 c_, c2, 1)
// The pool has no state, so (as in ultralytics' state dict) "m" owns no
// entries and is not registered.
//
// No hand-written backward: conv2d, batch_norm2d, silu, max_pool2d, concat on
// the tape. Checked by tests/nn/modules_grad_test.cpp.
#pragma once

#include <memory>

#include "nn/conv.h"

namespace auxft::nn {

class SPPF : public UnaryModule, public FreezableUnary {
 public:
  SPPF(int64_t c1, int64_t c2, int64_t k = 5, Generator* gen = nullptr);
  int emit(frozen::Builder& b, int x) const override;

  std::shared_ptr<Conv> cv1, cv2;
  Pool2dParams pool;

 private:
  Tensor forward_impl(const Tensor& x) override;
};

}  // namespace auxft::nn
