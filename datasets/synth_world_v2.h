// World v2 of the synthetic benchmark (`auxft data synth --world v2`,
// docs/data.md §4.1): a class is its shape and owns a colour family; the
// instances of a class differ only by cues a class-level detector never
// needs (pattern type, period, orientation, placement of the second colour,
// small marks), which the built-in oracle's local descriptors capture.
#pragma once

#include <cstdint>
#include <string>

#include "datasets/synth_objects.h"

namespace auxft::datasets::synth {

enum class World { kV1, kV2 };
World parse_world(const std::string& name);  // "v1" | "v2", else std::invalid_argument

// The colour family of a class: main and second colours have hue
// family_hue(cls) +- kFamilyHalfWidthDeg.
double family_hue(int cls);
constexpr double kFamilyHalfWidthDeg = 15.0;

// Two appearances a viewer could confuse: same pattern type and placement,
// orientation within 20 deg (mod 180) and period within a factor 1.25.
bool near_duplicate(const Appearance& a, const Appearance& b);

// The v2 appearance of instance `instance` of class `cls` (pure function).
// Personal instances (ids kPersonalBase + 0..2) get pairwise different
// pattern types; a pool instance (id < kPersonalBase) that would be a
// near_duplicate of one of its class's personal instances is re-drawn.
Appearance instance_appearance_v2(uint64_t seed, int cls, int instance);

// instance_appearance (v1) or instance_appearance_v2.
Appearance appearance_of(World world, uint64_t seed, int cls, int instance);

}  // namespace auxft::datasets::synth
