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
#include "train/train_options.h"

namespace auxft::train {

struct WarmupCosine {
  int64_t warmup_iters = 1000;
  int64_t total_iters = 1;
  double start_factor = 1e-6;
  double factor(int64_t k) const;
  // Sets every group's lr and weight_decay for step k from its base values.
  void apply(Optimizer& opt, int64_t k) const;
  // The largest factor over the run's steps 0..total_iters.
  double peak_factor() const;
};

// The warm-up of a run of total_iters steps. The reference's 1000 iterations
// stay when they are at most a fifth of the run (the lr then reaches >= 0.9 of
// --lr); in a shorter run, unless --warmup-iters was given, the warm-up is a
// tenth of the run (lr peaks near --lr). With `say`, a changed or too-long
// warm-up is reported on stderr.
int64_t warmup_for_run(const TrainOptions& o, int64_t total_iters, bool say);

}  // namespace auxft::train
