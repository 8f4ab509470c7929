#include "train/distillation_loss.h"

#include <stdexcept>

#include "core/ops/ops.h"
#include "nn/translator.h"

namespace auxft::train {

Tensor distillation_loss(const std::vector<Tensor>& R, const Tensor& oracle) {
  if (R.empty()) throw std::invalid_argument("distillation_loss: no Translator outputs");
  Tensor sum = nn::reconstruction_loss(R[0], oracle);
  for (size_t i = 1; i < R.size(); ++i) sum = add(sum, nn::reconstruction_loss(R[i], oracle));
  return sum;
}

double mean_cosine_similarity(const Tensor& a, const Tensor& b) {
  Tensor num = sum(mul(a, b), {1});
  Tensor den = mul(sqrt(sum(mul(a, a), {1})), sqrt(sum(mul(b, b), {1})));
  return mean(div(num, add_scalar(den, 1e-8))).item();
}

}  // namespace auxft::train
