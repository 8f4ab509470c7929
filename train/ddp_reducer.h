// The gradient all-reduce of data-parallel training (as PyTorch DDP's
// Reducer): the parameters' gradients, in buckets of about --ddp-bucket-mb,
// are averaged over the ranks. A bucket is copied into one reusable flat
// buffer and its MPI_Iallreduce started as soon as the backward pass has
// finished every gradient in it (core/autograd/tape.h's GradReadyHook), in a
// fixed bucket order on every rank (non-blocking collectives must be started
// in the same order everywhere); finish() starts what is left, waits, and
// writes sum / N back. Each parameter's slot carries a presence flag, so a
// parameter that got no gradient on some ranks (a branch no local image
// reached) ends with the average over all ranks, and one that got none on
// any rank keeps no gradient, as in a single process.
#pragma once

#include <cstdint>
#include <unordered_map>
#include <vector>

#include "core/tensor.h"
#include "dist/process_group.h"

namespace auxft::train {

// Where the all-reduce time went, summed over the steps so far (this rank's;
// gather() makes them the job's). finish() splits the time after this rank's
// backward with one barrier: before it, the rank waits for the slowest
// rank's backward (skew: load imbalance, not communication); after it, every
// rank has finished backward and what is left is the all-reduce that backward
// did not hide (exposed).
struct ReducerStats {
  int64_t steps = 0;
  int64_t buckets_started_in_backward = 0;    // of steps * buckets
  int64_t buckets_completed_in_backward = 0;  // all-reduce done before this rank's backward ended
  double skew_s = 0;      // in the barrier: waiting for a slower rank to finish its backward
  double exposed_s = 0;   // after the barrier, waiting for the all-reduces: not hidden
  double blocking_s = 0;  // one blocking all-reduce of every bucket, measured once at start (the cost unhidden)
};

class GradientReducer {
 public:
  // params: float32 leaves, in forward order; bucket_mb > 0. Measures
  // blocking_s (collective). Buckets are filled from the first parameters
  // (whose gradients backward finishes last), the first of them holding at
  // most min(bucket_mb, 1) MiB: its all-reduce starts when backward ends and
  // cannot be hidden, so it is kept small (PyTorch DDP's small first bucket,
  // at the other end).
  GradientReducer(const dist::ProcessGroup& group, std::vector<Tensor> params, double bucket_mb);
  size_t buckets() const { return buckets_.size(); }
  int64_t bytes() const { return static_cast<int64_t>(buffer_.size() * sizeof(float)); }

  // Before backward: every bucket waits for its gradients again.
  void begin_step();
  // The GradReadyHook: copies the leaf's gradient if it is a parameter,
  // starts the buckets that became ready, in order, and tests the pending
  // ones: OpenMPI progresses a non-blocking collective only inside MPI calls,
  // so without these tests nothing would move until finish().
  void on_grad_ready(const TensorImpl& leaf);
  // After backward (or instead of it, for a rank without a batch): starts
  // the remaining buckets, waits for all and writes the averages back.
  void finish();
  const ReducerStats& stats() const { return stats_; }
  // Collective (every rank calls it): the job's stats: skew and exposed the
  // slowest rank's (max), the bucket counts summed over the ranks.
  void gather();
  std::string summary() const;  // one line for the end of the run

 private:
  struct Bucket {
    std::vector<size_t> params;  // indices into params_
    int64_t begin = 0, numel = 0;  // gradient floats in buffer_; then one presence flag per parameter
    size_t waiting = 0;            // parameters whose gradient is not final yet
    bool started = false;
  };
  void copy_in(size_t param);
  void start_ready_buckets(bool all);
  void test_pending();
  void write_back(const Bucket& b);

  const dist::ProcessGroup& group_;
  std::vector<Tensor> params_;
  std::vector<int64_t> offset_;        // of each parameter's gradient in buffer_
  std::vector<size_t> bucket_of_;      // of each parameter
  std::vector<bool> copied_;           // this step
  std::unordered_map<const TensorImpl*, size_t> index_of_;
  std::vector<Bucket> buckets_;
  std::vector<dist::Request> requests_;  // one per bucket
  std::vector<float> buffer_;
  size_t next_start_ = 0;    // buckets [0, next_start_) are started
  size_t first_pending_ = 0;  // buckets [0, first_pending_) have completed
  bool in_backward_ = false;
  ReducerStats stats_;
  int ranks_in_stats_ = 1;  // after gather(): the bucket counts are over this many ranks
};

}  // namespace auxft::train
