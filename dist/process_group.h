// The process group of a data-parallel launch: MPI's COMM_WORLD when the
// program was started by mpirun (and built with MPI), one process of rank 0
// otherwise. Everything here is a no-op for one process, so single-process
// code calls it unconditionally.
//
//   dist::init(&argc, &argv);           // first thing in main()
//   auto& g = dist::world();
//   if (g.size() > 1) g.allreduce_sum(grad.data(), n);
//   if (g.is_main()) save(...);
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace auxft::dist {

// True when this build has MPI (CMake found it; AUXFT_WITH_MPI).
bool built_with_mpi();

// True when the environment says a launcher started us as one of several
// ranks (OMPI_COMM_WORLD_SIZE, PMI_SIZE or PMIX_RANK set).
bool launched_by_mpirun();

// Initialises MPI (thread level FUNNELED: only the main thread calls MPI)
// when launched by mpirun; otherwise does nothing. Throws when launched by
// mpirun with more than one rank but built without MPI. Safe to call twice.
void init(int* argc, char*** argv);

// MPI_Finalize when init started MPI (also registered with atexit).
void finalize();

// A non-blocking collective in flight; wait() before reading its buffer.
// Destroying an unwaited request waits.
class Request {
 public:
  Request();  // out of line: Impl is complete only in process_group.cpp
  Request(Request&&) noexcept;
  Request& operator=(Request&&) noexcept;
  ~Request();
  void wait();
  // Lets MPI progress the collective (MPI_Test); true once it has completed
  // (the request is then done, as after wait()).
  bool test();
  bool pending() const { return impl_ != nullptr; }

 private:
  friend class ProcessGroup;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

class ProcessGroup {
 public:
  int rank() const { return rank_; }
  int size() const { return size_; }
  bool is_main() const { return rank_ == 0; }

  void barrier() const;
  // In place, summed over ranks, the same bits on every rank.
  void allreduce_sum(float* data, size_t n) const;
  void allreduce_sum(double* data, size_t n) const;
  void allreduce_sum(int64_t* data, size_t n) const;
  void allreduce_max(int64_t* data, size_t n) const;
  Request iallreduce_sum(float* data, size_t n) const;  // non-blocking
  void broadcast(void* data, size_t bytes, int root = 0) const;
  void broadcast(std::string& s, int root = 0) const;  // resized on the receivers
  // Every rank's string, in rank order.
  std::vector<std::string> allgather(const std::string& s) const;
  // Ends every rank of the job (MPI_Abort) after printing the message; for
  // one process, prints and exits with the code.
  [[noreturn]] void abort(const std::string& message, int code = 1) const;

 private:
  friend ProcessGroup& world();
  friend void init(int* argc, char*** argv);
  int rank_ = 0, size_ = 1;
};

// The world group (rank 0 of 1 before init or without mpirun).
ProcessGroup& world();

}  // namespace auxft::dist
