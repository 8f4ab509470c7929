// Learning-rate schedules, as functions of the optimizer step k (the number of
// steps already taken), so that resuming needs only k.
//
// WarmupCosine is the AuXFT reference's ChainedScheduler(LinearLR(start 1e-6,
// 1000 iters), CosineAnnealingLR(T_max = total, eta_min 0)):
//   factor(k) = [s + (1 - s) * min(k, W) / W] * 1/2 (1 + cos(pi k / T))
// and weight decay follows the same factor (wd = base_wd * factor), as the
// reference rescales it before every step.
#pragma once

#include <cstdint>

#include "train/optimizer.h"

namespace auxft::train {

struct WarmupCosine {
  int64_t warmup_iters = 1000;
  int64_t total_iters = 1;
  double start_factor = 1e-6;
  double factor(int64_t k) const;
  // Sets every group's lr and weight_decay for step k from its base values.
  void apply(Optimizer& opt, int64_t k) const;
};

}  // namespace auxft::train
