#include "train/schedule.h"

#include <algorithm>
#include <cmath>

namespace auxft::train {

double WarmupCosine::factor(int64_t k) const {
  const double warm = warmup_iters > 0
                          ? start_factor + (1.0 - start_factor) *
                                               static_cast<double>(std::min(k, warmup_iters)) /
                                               static_cast<double>(warmup_iters)
                          : 1.0;
  const double T = static_cast<double>(std::max<int64_t>(total_iters, 1));
  return warm * 0.5 * (1.0 + std::cos(M_PI * static_cast<double>(k) / T));
}

void WarmupCosine::apply(Optimizer& opt, int64_t k) const {
  const double f = factor(k);
  for (ParamGroup& g : opt.groups()) {
    g.lr = g.base_lr * f;
    g.weight_decay = g.base_weight_decay * f;
  }
}

}  // namespace auxft::train
