// CPython's `random` module, bit-exact for what the AuXFT evaluation uses:
// random.seed(int) (MT19937 init_by_array over the integer's 32-bit words),
// getrandbits, random(), _randbelow and random.sample. The POD episodes are
// drawn with random.seed(e) then random.sample per class (auxft.md §6.1);
// emulating it reproduces the reference's support sets exactly.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace auxft::personalize {

class PyRandom {
 public:
  explicit PyRandom(uint64_t seed = 0) { seed_int(seed); }
  void seed_int(uint64_t a);      // random.seed(a) for an int a >= 0
  uint32_t genrand_uint32();
  uint64_t getrandbits(int k);    // 0 <= k <= 64
  double random();                // random.random()
  uint64_t randbelow(uint64_t n); // random._randbelow(n), n >= 1
  // The positions random.sample(population_of_size_n, k) picks, in order.
  // Throws std::invalid_argument unless 0 <= k <= n.
  std::vector<size_t> sample(size_t n, size_t k);

 private:
  void init_genrand(uint32_t s);
  void init_by_array(const std::vector<uint32_t>& key);
  uint32_t mt_[624];
  int mti_ = 625;
};

}  // namespace auxft::personalize
