// C2f (see nn/yolo/c2f.h).
#include "nn/yolo/c2f.h"

#include "nn/frozen/builder.h"

namespace auxft::nn {

C2f::C2f(int64_t c1, int64_t c2, int64_t n, bool shortcut, double e, Generator* gen)
    : c(static_cast<int64_t>(static_cast<double>(c2) * e)) {
  cv1 = register_module("cv1", std::make_shared<Conv>(c1, 2 * c, 1, 1, gen));
  cv2 = register_module("cv2", std::make_shared<Conv>((2 + n) * c, c2, 1, 1, gen));
  m = register_module("m", std::make_shared<Sequential>());
  for (int64_t i = 0; i < n; ++i) m->push_back(std::make_shared<Bottleneck>(c, c, shortcut, std::array<int64_t, 2>{3, 3}, 1.0, gen));
}

Tensor C2f::forward_impl(const Tensor& x) {
  std::vector<Tensor> y = split(cv1->forward(x), {c, c}, 1);
  {
    // m is walked, not called: every Bottleneck output joins the concat.
    const ModuleScope in_m = m->enter_scope();
    for (size_t i = 0; i < m->size(); ++i) y.push_back((*m)[i].forward(y.back()));
  }
  return cv2->forward(concat(y, 1));
}

int C2f::emit(frozen::Builder& b, int x) const {
  const int y = b.emit(*cv1, x);
  std::vector<int> ys{b.add(frozen::Slice{0, c}, {y}, "split0"), b.add(frozen::Slice{c, c}, {y}, "split1")};
  {
    const frozen::Builder::Scope in_m = b.enter(m->name());
    for (size_t i = 0; i < m->size(); ++i) ys.push_back(b.emit(static_cast<const Bottleneck&>((*m)[i]), ys.back()));
  }
  return b.emit(*cv2, b.add(frozen::Concat{}, ys, "cat"));
}

}  // namespace auxft::nn
