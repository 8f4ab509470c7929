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

// Where the all-reduce time went, summed over the steps so far.
struct ReducerStats {
  int64_t steps = 0;
  int64_t buckets_started_in_backward = 0;  // of steps * buckets
  double exposed_s = 0;   // waiting in finish(), after backward: not hidden
  double blocking_s = 0;  // one blocking all-reduce of every bucket, measured once at start (the cost unhidden)
};

class GradientReducer {
 public:
  // params: float32 leaves; bucket_mb > 0. Measures blocking_s (collective).
  GradientReducer(const dist::ProcessGroup& group, std::vector<Tensor> params, double bucket_mb);
  size_t buckets() const { return buckets_.size(); }
  int64_t bytes() const { return static_cast<int64_t>(buffer_.size() * sizeof(float)); }

  // Before backward: every bucket waits for its gradients again.
  void begin_step();
  // The GradReadyHook: copies the leaf's gradient if it is a parameter and
  // starts the buckets that became ready, in order.
  void on_grad_ready(const TensorImpl& leaf);
  // After backward (or instead of it, for a rank without a batch): starts
  // the remaining buckets, waits for all and writes the averages back.
  void finish();
  const ReducerStats& stats() const { return stats_; }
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
  size_t next_start_ = 0;
  bool in_backward_ = false;
  ReducerStats stats_;
};

}  // namespace auxft::train
