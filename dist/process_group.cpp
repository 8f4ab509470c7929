// dist::ProcessGroup over MPI's COMM_WORLD, or one process without MPI.
#include "dist/process_group.h"

#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#ifdef AUXFT_WITH_MPI
#include <mpi.h>
#endif

namespace auxft::dist {

namespace {

bool& mpi_started() {
  static bool started = false;
  return started;
}

long env_int(const char* name) {
  const char* v = std::getenv(name);
  return v ? std::strtol(v, nullptr, 10) : -1;
}

#ifdef AUXFT_WITH_MPI
void check(int rc, const char* what) {
  if (rc == MPI_SUCCESS) return;
  char msg[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, msg, &len);
  throw std::runtime_error(std::string("MPI: ") + what + " failed: " + std::string(msg, len));
}
#endif

}  // namespace

bool built_with_mpi() {
#ifdef AUXFT_WITH_MPI
  return true;
#else
  return false;
#endif
}

bool launched_by_mpirun() {
  return env_int("OMPI_COMM_WORLD_SIZE") >= 1 || env_int("PMI_SIZE") >= 1 || std::getenv("PMIX_RANK") != nullptr;
}

void init(int* argc, char*** argv) {
  if (mpi_started() || !launched_by_mpirun()) return;
#ifdef AUXFT_WITH_MPI
  int provided = 0;
  check(MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
  mpi_started() = true;
  std::atexit(finalize);
  ProcessGroup& g = world();
  MPI_Comm_rank(MPI_COMM_WORLD, &g.rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &g.size_);
#else
  (void)argc;
  (void)argv;
  long n = env_int("OMPI_COMM_WORLD_SIZE");
  if (n < 0) n = env_int("PMI_SIZE");
  if (n > 1)
    throw std::runtime_error("started by mpirun with " + std::to_string(n) +
                             " ranks, but this auxft was built without MPI (install libopenmpi-dev and rebuild)");
#endif
}

void finalize() {
#ifdef AUXFT_WITH_MPI
  if (!mpi_started()) return;
  int done = 0;
  MPI_Finalized(&done);
  if (!done) MPI_Finalize();
#endif
}

ProcessGroup& world() {
  static ProcessGroup g;
  return g;
}

struct Request::Impl {
#ifdef AUXFT_WITH_MPI
  MPI_Request req = MPI_REQUEST_NULL;
#endif
};

Request::Request() = default;
Request::Request(Request&&) noexcept = default;
Request& Request::operator=(Request&& o) noexcept {
  if (this != &o) {
    wait();
    impl_ = std::move(o.impl_);
  }
  return *this;
}
Request::~Request() {
  try {
    wait();
  } catch (...) {
  }
}

void Request::wait() {
  if (!impl_) return;
#ifdef AUXFT_WITH_MPI
  check(MPI_Wait(&impl_->req, MPI_STATUS_IGNORE), "MPI_Wait");
#endif
  impl_.reset();
}

bool Request::test() {
  if (!impl_) return true;
#ifdef AUXFT_WITH_MPI
  int done = 0;
  check(MPI_Test(&impl_->req, &done, MPI_STATUS_IGNORE), "MPI_Test");
  if (!done) return false;
#endif
  impl_.reset();
  return true;
}

#ifdef AUXFT_WITH_MPI
#define AUXFT_MPI_ACTIVE (mpi_started() && size_ > 1)
#endif

void ProcessGroup::barrier() const {
#ifdef AUXFT_WITH_MPI
  if (AUXFT_MPI_ACTIVE) check(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier");
#endif
}

void ProcessGroup::allreduce_sum(float* data, size_t n) const {
#ifdef AUXFT_WITH_MPI
  if (AUXFT_MPI_ACTIVE && n)
    check(MPI_Allreduce(MPI_IN_PLACE, data, static_cast<int>(n), MPI_FLOAT, MPI_SUM, MPI_COMM_WORLD), "MPI_Allreduce");
#else
  (void)data, (void)n;
#endif
}

void ProcessGroup::allreduce_sum(double* data, size_t n) const {
#ifdef AUXFT_WITH_MPI
  if (AUXFT_MPI_ACTIVE && n)
    check(MPI_Allreduce(MPI_IN_PLACE, data, static_cast<int>(n), MPI_DOUBLE, MPI_SUM, MPI_COMM_WORLD), "MPI_Allreduce");
#else
  (void)data, (void)n;
#endif
}

void ProcessGroup::allreduce_sum(int64_t* data, size_t n) const {
#ifdef AUXFT_WITH_MPI
  if (AUXFT_MPI_ACTIVE && n)
    check(MPI_Allreduce(MPI_IN_PLACE, data, static_cast<int>(n), MPI_INT64_T, MPI_SUM, MPI_COMM_WORLD), "MPI_Allreduce");
#else
  (void)data, (void)n;
#endif
}

void ProcessGroup::allreduce_max(int64_t* data, size_t n) const {
#ifdef AUXFT_WITH_MPI
  if (AUXFT_MPI_ACTIVE && n)
    check(MPI_Allreduce(MPI_IN_PLACE, data, static_cast<int>(n), MPI_INT64_T, MPI_MAX, MPI_COMM_WORLD), "MPI_Allreduce");
#else
  (void)data, (void)n;
#endif
}

Request ProcessGroup::iallreduce_sum(float* data, size_t n) const {
  Request r;
#ifdef AUXFT_WITH_MPI
  if (AUXFT_MPI_ACTIVE && n) {
    r.impl_ = std::make_unique<Request::Impl>();
    check(MPI_Iallreduce(MPI_IN_PLACE, data, static_cast<int>(n), MPI_FLOAT, MPI_SUM, MPI_COMM_WORLD, &r.impl_->req),
          "MPI_Iallreduce");
  }
#else
  (void)data, (void)n;
#endif
  return r;
}

void ProcessGroup::broadcast(void* data, size_t bytes, int root) const {
#ifdef AUXFT_WITH_MPI
  if (AUXFT_MPI_ACTIVE && bytes)
    check(MPI_Bcast(data, static_cast<int>(bytes), MPI_BYTE, root, MPI_COMM_WORLD), "MPI_Bcast");
#else
  (void)data, (void)bytes, (void)root;
#endif
}

void ProcessGroup::broadcast(std::string& s, int root) const {
  if (size_ == 1) return;
  int64_t n = static_cast<int64_t>(s.size());
  broadcast(&n, sizeof n, root);
  s.resize(static_cast<size_t>(n));
  broadcast(s.data(), s.size(), root);
}

std::vector<std::string> ProcessGroup::allgather(const std::string& s) const {
  std::vector<std::string> all(static_cast<size_t>(size_));
  if (size_ == 1) {
    all[0] = s;
    return all;
  }
  for (int r = 0; r < size_; ++r) {
    std::string v = r == rank_ ? s : std::string();
    broadcast(v, r);
    all[static_cast<size_t>(r)] = std::move(v);
  }
  return all;
}

void ProcessGroup::abort(const std::string& message, int code) const {
  std::fprintf(stderr, "auxft: error: %s%s\n", size_ > 1 ? ("rank " + std::to_string(rank_) + ": ").c_str() : "",
               message.c_str());
  std::fflush(stderr);
#ifdef AUXFT_WITH_MPI
  if (AUXFT_MPI_ACTIVE) MPI_Abort(MPI_COMM_WORLD, code);
#endif
  std::exit(code);
}

}  // namespace auxft::dist
