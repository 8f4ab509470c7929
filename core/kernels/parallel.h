// Thread-level parallelism for the elementwise, normalisation and pooling
// kernels: OpenMP, and only when the work is big enough to pay for waking
// the threads. Never nests (BLAS/Eigen GEMM threads must not run inside an
// OpenMP region, and a region inside a region would oversubscribe the cores).
#pragma once

#include <omp.h>

#include <algorithm>
#include <cstdint>
#include <exception>

namespace auxft {

// An exception leaving an OpenMP region calls std::terminate (an abort the
// user cannot act on, issue 15): each thread's part runs under run(), the
// first exception is kept and rethrown on the calling thread after the region.
class RegionException {
 public:
  template <typename G>
  void run(G&& g) noexcept {
    try {
      g();
    } catch (...) {
#pragma omp critical(auxft_region_exception)
      if (!first_) first_ = std::current_exception();
    }
  }
  void rethrow_if_any() const {
    if (first_) std::rethrow_exception(first_);
  }

 private:
  std::exception_ptr first_;
};

inline int num_threads() { return omp_get_max_threads(); }
void set_num_threads(int n);  // n clamped to [1, util::kMaxThreads]; also bounds Eigen's GEMM threads

// Calls f(begin, end) over [0, n) split in contiguous blocks, one per thread.
// Runs inline when n * cost_per_item is below ~64k element-ops, or when
// already inside a parallel region. Deterministic: block boundaries depend
// only on n and the thread count, never on timing.
template <typename F>
void parallel_for(int64_t n, int64_t cost_per_item, F&& f) {
  if (n <= 0) return;
  const int threads = omp_in_parallel() ? 1 : omp_get_max_threads();
  if (threads <= 1 || n * cost_per_item < (1 << 16) || n == 1) {
    f(int64_t{0}, n);
    return;
  }
  RegionException error;
#pragma omp parallel num_threads(threads)
  {
    const int64_t t = omp_get_thread_num(), nt = omp_get_num_threads();
    const int64_t begin = n * t / nt, end = n * (t + 1) / nt;
    if (begin < end) error.run([&] { f(begin, end); });
  }
  error.rethrow_if_any();
}

}  // namespace auxft

namespace auxft {

// The (outer, blk) matrix laid flat, split evenly over the threads (by
// elements, so a few huge rows still spread): calls f(o, j, len) for each run
// of row o, columns [j, j + len). Used by concat and split to move a column
// block between a narrow and a wide matrix.
template <typename F>
void parallel_block_runs(int64_t outer, int64_t blk, F&& f) {
  parallel_for(outer * blk, 1, [&](int64_t lo, int64_t hi) {
    for (int64_t i = lo; i < hi;) {
      const int64_t o = i / blk, j = i % blk, len = std::min(blk - j, hi - i);
      f(o, j, len);
      i += len;
    }
  });
}

// Calls f(i) for every item i in [0, n), items handed out to threads one at
// a time (OpenMP dynamic schedule). Meant for items that own disjoint
// outputs and reduce inside in a fixed order: each item then computes the
// same values whichever thread runs it, so results stay bitwise
// reproducible; what the dynamic hand-out buys is balance: a short last
// tile, or a thread that the OS deschedules on this shared machine, no
// longer stalls the other thread at the end of a static block. Runs inline
// below ~64k element-ops of work, for one item (a GEMM inside may then split
// across the threads itself), or inside a parallel region.
template <typename F>
void parallel_items(int64_t n, int64_t cost_per_item, F&& f) {
  const int threads = omp_in_parallel() ? 1 : omp_get_max_threads();
  if (threads <= 1 || n <= 1 || n * cost_per_item < (1 << 16)) {
    for (int64_t i = 0; i < n; ++i) f(i);
    return;
  }
  RegionException error;
#pragma omp parallel for schedule(dynamic, 1) num_threads(static_cast<int>(std::min<int64_t>(threads, n)))
  for (int64_t i = 0; i < n; ++i) error.run([&] { f(i); });
  error.rethrow_if_any();
}

}  // namespace auxft
