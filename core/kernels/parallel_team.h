// One OpenMP team whose threads each get their part by number, with the
// exception forwarding of parallel.h (issue 15): GEMM splits C by the team's
// real size (gemm.cpp), and its blocks allocate (the AVX-512 kernel's pack
// buffers, Eigen's blocking buffers above its stack limit), so a
// std::bad_alloc on a worker must reach the caller instead of calling
// std::terminate.
#pragma once

#include <omp.h>

#include <cstdint>

#include "core/kernels/parallel.h"

namespace auxft {

// Runs part(t, nt) on every thread t in [0, nt) of a team of at most
// `threads` (nt: the size OpenMP gave the team); the first exception any part
// throws is rethrown on the calling thread once the team has finished.
template <typename Part>
void parallel_team(int threads, Part&& part) {
  RegionException error;
#pragma omp parallel num_threads(threads)
  {
    const int64_t t = omp_get_thread_num(), nt = omp_get_num_threads();
    error.run([&] { part(t, nt); });
  }
  error.rethrow_if_any();
}

}  // namespace auxft
