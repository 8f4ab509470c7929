#include "core/allocator.h"

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <new>
#include <unordered_map>
#include <vector>

namespace auxft {
namespace {

struct Cache {
  std::mutex mu;
  std::unordered_map<size_t, std::vector<void*>> free_lists;
  AllocatorStats stats;
  ~Cache() {
    for (auto& [size, list] : free_lists)
      for (void* p : list) std::free(p);
  }
};

std::atomic<bool> g_poison{false};

Cache& cache() {
  static Cache* c = new Cache();  // leaked on purpose: storages may die during static destruction
  return *c;
}

}  // namespace

size_t allocator_round_size(size_t bytes) {
  // Small blocks to a multiple of 512 bytes; larger ones to one of four steps
  // per power of two (<= 25% waste), so reuse across slightly different
  // shapes (e.g. rect batches) still hits the cache.
  if (bytes <= 4096) return ((bytes + 511) / 512) * 512;
  size_t p = 4096;
  while (p * 2 <= bytes) p *= 2;
  size_t step = p / 4;
  return ((bytes + step - 1) / step) * step;
}

void* storage_alloc_unpoisoned(size_t bytes);

void* storage_alloc(size_t bytes) {
  void* p = storage_alloc_unpoisoned(bytes);
  if (g_poison.load(std::memory_order_relaxed)) std::memset(p, 0xFF, bytes);
  return p;
}

void set_allocator_poison(bool on) { g_poison = on; }

void* storage_alloc_unpoisoned(size_t bytes) {
  size_t size = allocator_round_size(bytes == 0 ? 1 : bytes);
  Cache& c = cache();
  {
    std::lock_guard<std::mutex> lock(c.mu);
    auto it = c.free_lists.find(size);
    if (it != c.free_lists.end() && !it->second.empty()) {
      void* p = it->second.back();
      it->second.pop_back();
      c.stats.bytes_cached -= size;
      c.stats.bytes_in_use += size;
      c.stats.cache_hits++;
      if (c.stats.bytes_in_use > c.stats.peak_bytes_in_use)
        c.stats.peak_bytes_in_use = c.stats.bytes_in_use;
      return p;
    }
  }
  void* p = std::aligned_alloc(64, size);
  if (!p) throw std::bad_alloc();
  std::lock_guard<std::mutex> lock(c.mu);
  c.stats.system_allocs++;
  c.stats.bytes_in_use += size;
  if (c.stats.bytes_in_use > c.stats.peak_bytes_in_use)
    c.stats.peak_bytes_in_use = c.stats.bytes_in_use;
  return p;
}

void storage_free(void* ptr, size_t bytes) {
  if (!ptr) return;
  size_t size = allocator_round_size(bytes == 0 ? 1 : bytes);
  Cache& c = cache();
  std::lock_guard<std::mutex> lock(c.mu);
  c.free_lists[size].push_back(ptr);
  c.stats.bytes_in_use -= size;
  c.stats.bytes_cached += size;
}

AllocatorStats allocator_stats() {
  Cache& c = cache();
  std::lock_guard<std::mutex> lock(c.mu);
  return c.stats;
}

void release_cached() {
  Cache& c = cache();
  std::lock_guard<std::mutex> lock(c.mu);
  for (auto& [size, list] : c.free_lists)
    for (void* p : list) std::free(p);
  c.free_lists.clear();
  c.stats.bytes_cached = 0;
}

}  // namespace auxft
