// SPPF (see nn/yolo/sppf.h).
#include "nn/yolo/sppf.h"

#include "core/autograd/tape.h"
#include "nn/frozen/builder.h"

namespace auxft::nn {

SPPF::SPPF(int64_t c1, int64_t c2, int64_t k, Generator* gen) {
  const int64_t c_ = c1 / 2;
  cv1 = register_module("cv1", std::make_shared<Conv>(c1, c_, 1, 1, gen));
  cv2 = register_module("cv2", std::make_shared<Conv>(c_ * 4, c2, 1, 1, gen));
  pool.kernel = {k, k};
  pool.stride = {1, 1};
  pool.padding = {k / 2, k / 2};
}

Tensor SPPF::forward_impl(const Tensor& x) {
  Tensor x1 = cv1->forward(x);
  Tensor y1, y2, y3;
  {
    const ModuleScope pool_scope("m");  // ultralytics' stateless nn.MaxPool2d, not registered
    y1 = max_pool2d(x1, pool);
    y2 = max_pool2d(y1, pool);
    y3 = max_pool2d(y2, pool);
  }
  return cv2->forward(concat({x1, y1, y2, y3}, 1));
}

int SPPF::emit(frozen::Builder& b, int x) const {
  const int x1 = b.emit(*cv1, x);
  const frozen::MaxPool mp{pool.kernel[0]};  // stride 1, padding k / 2, as pool
  const int y1 = b.add(mp, {x1}, "m"), y2 = b.add(mp, {y1}, "m"), y3 = b.add(mp, {y2}, "m");
  return b.emit(*cv2, b.add(frozen::Concat{}, {x1, y1, y2, y3}, "cat"));
}

}  // namespace auxft::nn
