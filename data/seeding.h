// Seed mixing for reproducible, thread-count-independent randomness: every
// image (synthetic scene, augmented sample) draws from its own generator
// seeded by mix_seed(...) of its ids, so the order in which threads reach the
// images does not change any result.
#pragma once

#include <cstdint>

namespace auxft::data {

// splitmix64 of a combined with b.
inline uint64_t mix_seed(uint64_t a, uint64_t b) {
  uint64_t z = a ^ (b + 0x9E3779B97F4A7C15ull + (a << 6) + (a >> 2));
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

}  // namespace auxft::data
