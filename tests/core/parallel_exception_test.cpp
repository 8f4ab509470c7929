// core/kernels/parallel.h: an exception thrown inside an OpenMP region is
// forwarded to the caller instead of calling std::terminate (issue 15; an
// allocation failing inside a kernel's threads used to abort the program).
#include <gtest/gtest.h>

#include <atomic>
#include <new>
#include <stdexcept>

#include "core/kernels/parallel.h"
#include "core/kernels/parallel_team.h"

namespace {

struct TwoThreads {  // the regions run inline on one thread
  int before = auxft::num_threads();
  TwoThreads() { auxft::set_num_threads(2); }
  ~TwoThreads() { auxft::set_num_threads(before); }
};

TEST(ParallelException, ParallelForRethrowsOnTheCallingThread) {
  TwoThreads two;
  std::atomic<int> blocks{0};
  EXPECT_THROW(auxft::parallel_for(1 << 20, 1,
                                   [&](int64_t begin, int64_t) {
                                     ++blocks;
                                     if (begin > 0) throw std::bad_alloc();  // the second thread's block
                                   }),
               std::bad_alloc);
  EXPECT_EQ(blocks.load(), 2);  // it really ran on two threads
}

TEST(ParallelException, ParallelItemsRethrowsTheFirstException) {
  TwoThreads two;
  try {
    auxft::parallel_items(64, 1 << 16, [](int64_t i) {
      if (i == 40) throw std::runtime_error("item 40 failed");
    });
    ADD_FAILURE() << "no exception";
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "item 40 failed");
  }
}

// GEMM's per-thread split of C (core/kernels/gemm.cpp) runs its blocks in parallel_team.
TEST(ParallelException, ParallelTeamRethrowsAWorkersException) {
  TwoThreads two;
  std::atomic<int> parts{0};
  std::atomic<int64_t> team{0};
  EXPECT_THROW(auxft::parallel_team(2,
                                    [&](int64_t t, int64_t nt) {
                                      ++parts;
                                      team = nt;
                                      if (t == nt - 1) throw std::bad_alloc();  // the last thread's block
                                    }),
               std::bad_alloc);
  EXPECT_EQ(parts.load(), team.load());  // every thread ran its part
  EXPECT_EQ(team.load(), 2);
}

TEST(ParallelException, NoExceptionLeavesResultsAlone) {
  TwoThreads two;
  std::atomic<int64_t> sum{0};
  auxft::parallel_for(1 << 20, 1, [&](int64_t b, int64_t e) { sum += e - b; });
  EXPECT_EQ(sum.load(), 1 << 20);
}

}  // namespace
