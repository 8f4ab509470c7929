#include "datasets/synth_world_v2.h"

#include <cmath>
#include <stdexcept>

#include "core/random.h"

namespace auxft::datasets::synth {

World parse_world(const std::string& name) {
  if (name == "v1") return World::kV1;
  if (name == "v2") return World::kV2;
  throw std::invalid_argument("unknown synth world '" + name + "' (v1 or v2)");
}

double family_hue(int cls) { return cls < kNumCoarse ? 60.0 * cls : 30.0; }

bool near_duplicate(const Appearance& a, const Appearance& b) {
  if (a.pattern != b.pattern || a.placement != b.placement) return false;
  const double d = std::fabs(std::remainder(a.angle - b.angle, M_PI));  // orientation is mod 180 deg
  const double ratio = std::max(a.period, b.period) / std::min(a.period, b.period);
  return d < 20.0 * M_PI / 180.0 && ratio < 1.25;
}

namespace {

// One draw of a v2 appearance; `attempt` > 0 re-draws a rejected pool instance.
Appearance draw_v2(uint64_t seed, int cls, int instance, uint64_t attempt) {
  Generator g(mix_seed(mix_seed(mix_seed(seed, 0xF2A11ull + static_cast<uint64_t>(cls)), static_cast<uint64_t>(instance)),
                       attempt));
  const double base = family_hue(cls), w = kFamilyHalfWidthDeg;
  Appearance a;
  const double v1 = g.uniform(0.6, 0.95);
  a.c1 = hsv_colour(base + g.uniform(-w, w), g.uniform(0.55, 0.9), v1);
  a.c2 = hsv_colour(base + g.uniform(-w, w), g.uniform(0.55, 0.95), v1 * g.uniform(0.35, 0.6));
  a.c3 = hsv_colour(base + g.uniform(-w, w), g.uniform(0.1, 0.3), g.uniform(0.2, 0.45));
  a.mark_colour = hsv_colour(base + g.uniform(-w, w), g.uniform(0.05, 0.25), g.uniform(0.85, 1.0));
  // The pattern cycles with the id from a per-class start, so consecutive ids
  // (the personal instances) always get different pattern types.
  Generator gc(mix_seed(seed, 0xF2A7ull + static_cast<uint64_t>(cls)));
  const int first = static_cast<int>(gc.randint(kNumPatterns));
  a.pattern = static_cast<Pattern>((first + instance) % kNumPatterns);
  a.period = g.uniform(10, 28);
  a.angle = g.uniform(0, M_PI);
  a.texture_seed = g.next_u64();
  a.placement = static_cast<Placement>(g.randint(kNumPlacements));
  const int n_marks = static_cast<int>(g.randint(5));
  for (int k = 0; k < n_marks; ++k) {
    Mark m;
    m.u = g.uniform(0.2, 0.8), m.v = g.uniform(0.2, 0.8);
    m.size = g.uniform(0.05, 0.09);
    m.square = g.uniform() < 0.5;
    a.marks.push_back(m);
  }
  return a;
}

}  // namespace

Appearance instance_appearance_v2(uint64_t seed, int cls, int instance) {
  if (instance >= kPersonalBase) return draw_v2(seed, cls, instance, 0);
  for (uint64_t attempt = 0;; ++attempt) {
    Appearance a = draw_v2(seed, cls, instance, attempt);
    bool clash = false;
    for (int p = 0; p < kPersonalPerClass && !clash; ++p)
      clash = near_duplicate(a, draw_v2(seed, cls, kPersonalBase + p, 0));
    if (!clash) return a;
    // A draw clashes with probability ~0.5 %; 1000 clashes in a row means a bug.
    if (attempt > 1000) throw std::logic_error("synth v2: no appearance clear of the personal instances");
  }
}

Appearance appearance_of(World world, uint64_t seed, int cls, int instance) {
  return world == World::kV2 ? instance_appearance_v2(seed, cls, instance) : instance_appearance(seed, cls, instance);
}

}  // namespace auxft::datasets::synth
