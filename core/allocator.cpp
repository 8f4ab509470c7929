#include "core/allocator.h"

#include <atomic>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <new>
#include <unordered_map>
#include <vector>

// Under AddressSanitizer the cache would hide every out-of-bounds read of a
// tensor that stays inside its rounded block, and every use of a block after
// it went back to the cache (ASan sees one live malloc'ed block). So the
// sanitizer build poisons a block while it sits in the cache, and the padding
// past the requested size while it is handed out.
#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define AUXFT_ASAN 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__)
#define AUXFT_ASAN 1
#endif
#ifdef AUXFT_ASAN
#include <sanitizer/asan_interface.h>
#endif

namespace auxft {
namespace {

// Marks [p, p + size) unusable except its first `usable` bytes (no-ops outside ASan).
void poison_block(void* p, size_t usable, size_t size) {
#ifdef AUXFT_ASAN
  ASAN_UNPOISON_MEMORY_REGION(p, usable);
  ASAN_POISON_MEMORY_REGION(static_cast<char*>(p) + usable, size - usable);
#else
  (void)p, (void)usable, (void)size;
#endif
}
// Before a block goes back to the system allocator.
void unpoison_block(void* p, size_t size) {
#ifdef AUXFT_ASAN
  ASAN_UNPOISON_MEMORY_REGION(p, size);
#else
  (void)p, (void)size;
#endif
}

struct Cache {
  std::mutex mu;
  std::unordered_map<size_t, std::vector<void*>> free_lists;
  AllocatorStats stats;
  ~Cache() {
    for (auto& [size, list] : free_lists)
      for (void* p : list) {
        unpoison_block(p, size);
        std::free(p);
      }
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
      poison_block(p, bytes, size);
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
  poison_block(p, bytes, size);
  return p;
}

void storage_free(void* ptr, size_t bytes) {
  if (!ptr) return;
  size_t size = allocator_round_size(bytes == 0 ? 1 : bytes);
  Cache& c = cache();
  poison_block(ptr, 0, size);  // a cached block is nobody's until handed out again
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
    for (void* p : list) {
      unpoison_block(p, size);
      std::free(p);
    }
  c.free_lists.clear();
  c.stats.bytes_cached = 0;
}

}  // namespace auxft
