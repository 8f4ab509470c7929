#include "core/kernels/parallel.h"

#include <Eigen/Core>

#include "util/threads.h"

namespace auxft {

void set_num_threads(int n) {
  // libgomp crashes (SIGSEGV) when asked for ~100000 threads; any library
  // caller gets at most util::kMaxThreads.
  n = util::clamp_thread_count(n);
  omp_set_num_threads(n);
  Eigen::setNbThreads(n);
}

}  // namespace auxft
