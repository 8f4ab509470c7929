// A caching allocator for tensor storage.
//
// Why: a fresh 4 KiB page costs ~11 us to fault in on our VMs, so an engine
// that frees and re-mallocs its big activations every training step spends
// most of its time in the kernel. Freed blocks go to a free list keyed by
// their rounded size and are handed out again; memory returns to the system
// only on release_cached() (or at exit).
//
// Thread-safe. Blocks are 64-byte aligned (one AVX-512 vector / cache line).
#pragma once

#include <cstddef>

namespace auxft {

void* storage_alloc(size_t bytes);
void storage_free(void* ptr, size_t bytes);

struct AllocatorStats {
  size_t bytes_in_use = 0;      // handed out and not yet freed
  size_t bytes_cached = 0;      // freed, kept for reuse
  size_t peak_bytes_in_use = 0;
  size_t system_allocs = 0;     // calls that reached the system allocator
  size_t cache_hits = 0;
};
AllocatorStats allocator_stats();
void release_cached();  // return every cached block to the system

// Debugging aid for tests: when on, every block handed out is filled with
// 0xFF bytes (a NaN in float32 and float64), so an op that leaves part of its
// output unwritten shows NaNs instead of stale values.
void set_allocator_poison(bool on);

// Size class a request is rounded to (exposed for tests).
size_t allocator_round_size(size_t bytes);

}  // namespace auxft
