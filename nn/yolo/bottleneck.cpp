// Bottleneck (see nn/yolo/bottleneck.h).
#include "nn/yolo/bottleneck.h"

#include "nn/frozen/builder.h"

namespace auxft::nn {

Bottleneck::Bottleneck(int64_t c1, int64_t c2, bool shortcut, std::array<int64_t, 2> k, double e,
                       Generator* gen)
    : add(shortcut && c1 == c2) {
  const auto c_ = static_cast<int64_t>(static_cast<double>(c2) * e);
  cv1 = register_module("cv1", std::make_shared<Conv>(c1, c_, k[0], 1, gen));
  cv2 = register_module("cv2", std::make_shared<Conv>(c_, c2, k[1], 1, gen));
}

Tensor Bottleneck::forward_impl(const Tensor& x) {
  Tensor y = cv2->forward(cv1->forward(x));
  return add ? auxft::add(x, y) : y;
}

int Bottleneck::emit(frozen::Builder& b, int x) const {
  const int y = b.emit(*cv2, b.emit(*cv1, x));
  return add ? b.add(frozen::Add{}, {x, y}, "add") : y;
}

}  // namespace auxft::nn
