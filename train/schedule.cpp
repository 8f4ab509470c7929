#include "train/schedule.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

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

double WarmupCosine::peak_factor() const {
  double peak = 0;
  for (int64_t k = 0; k <= total_iters; ++k) peak = std::max(peak, factor(k));
  return peak;
}

int64_t warmup_for_run(const TrainOptions& o, int64_t total_iters, bool say) {
  const int64_t w = o.warmup_iters;
  if (w <= 0 || w * 5 <= total_iters) return w;
  const bool given = !o.explicit_options || o.explicit_options->count("warmup-iters") > 0;
  const int64_t chosen = given ? w : std::max<int64_t>(1, (total_iters + 5) / 10);
  if (say && given)
    std::fprintf(stderr,
                 "train: warning: --warmup-iters %lld is more than a fifth of this run's %lld iterations: the lr "
                 "peaks at %.3g x --lr (leave --warmup-iters out to warm up over a tenth of the run)\n",
                 static_cast<long long>(w), static_cast<long long>(total_iters),
                 WarmupCosine{w, total_iters, 1e-6}.peak_factor());
  if (say && !given)
    std::fprintf(stderr,
                 "train: warm-up shortened to %lld iterations, a tenth of this run's %lld: the reference's %lld "
                 "needs a run of at least %lld (here the lr would peak at %.3g x --lr; now %.3g); --warmup-iters "
                 "sets it\n",
                 static_cast<long long>(chosen), static_cast<long long>(total_iters), static_cast<long long>(w),
                 static_cast<long long>(5 * w), WarmupCosine{w, total_iters, 1e-6}.peak_factor(),
                 WarmupCosine{chosen, total_iters, 1e-6}.peak_factor());
  return chosen;
}

}  // namespace auxft::train
