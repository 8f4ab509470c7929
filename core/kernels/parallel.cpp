#include "core/kernels/parallel.h"

#include <Eigen/Core>

namespace auxft {

void set_num_threads(int n) {
  if (n < 1) n = 1;
  omp_set_num_threads(n);
  Eigen::setNbThreads(n);
}

}  // namespace auxft
