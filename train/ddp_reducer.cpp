#include "train/ddp_reducer.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <stdexcept>

namespace auxft::train {
namespace {

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Parameter groups from the first parameter on: the first holds about
// first_cap floats, the others about cap (a group closes once it reaches it).
std::vector<std::vector<size_t>> group_parameters(const std::vector<Tensor>& params, int64_t first_cap, int64_t cap) {
  std::vector<std::vector<size_t>> groups;
  int64_t filled = 0;
  for (size_t k = 0; k < params.size(); ++k) {
    if (groups.empty() || filled >= (groups.size() == 1 ? first_cap : cap)) {
      groups.emplace_back();
      filled = 0;
    }
    groups.back().push_back(k);
    filled += params[k].numel();
  }
  return groups;
}

}  // namespace

GradientReducer::GradientReducer(const dist::ProcessGroup& group, std::vector<Tensor> params, double bucket_mb)
    : group_(group), params_(std::move(params)) {
  if (!(bucket_mb > 0)) throw std::invalid_argument("ddp: bucket size must be > 0 MiB");
  for (const Tensor& p : params_)
    if (p.dtype() != DType::f32) throw std::invalid_argument("ddp: gradient all-reduce needs float32 parameters");
  const int64_t cap = std::max<int64_t>(1, static_cast<int64_t>(bucket_mb * 1024 * 1024 / sizeof(float)));
  const int64_t first_cap = std::min<int64_t>(cap, 1024 * 1024 / sizeof(float));
  std::vector<std::vector<size_t>> groups = group_parameters(params_, first_cap, cap);
  offset_.assign(params_.size(), 0);
  bucket_of_.assign(params_.size(), 0);
  // Bucket 0 holds the last parameters: backward finishes the head's gradients first.
  int64_t used = 0;
  for (size_t g = groups.size(); g-- > 0;) {
    Bucket& b = buckets_.emplace_back();
    b.begin = used;
    for (size_t j = groups[g].size(); j-- > 0;) {
      const size_t k = groups[g][j];
      offset_[k] = b.begin + b.numel;
      b.numel += params_[k].numel();
      b.params.push_back(k);
      bucket_of_[k] = buckets_.size() - 1;
      index_of_[&params_[k].impl()] = k;
    }
    used += b.numel + static_cast<int64_t>(b.params.size());  // the gradients, then one presence flag each
  }
  buffer_.assign(static_cast<size_t>(used), 0.0f);
  copied_.assign(params_.size(), false);
  requests_.resize(buckets_.size());
  // The unhidden cost, for the summary: the best of three blocking all-reduces of everything.
  group_.barrier();
  stats_.blocking_s = 1e30;
  for (int t = 0; t < 3; ++t) {
    const auto t0 = std::chrono::steady_clock::now();
    group_.allreduce_sum(buffer_.data(), buffer_.size());
    stats_.blocking_s = std::min(stats_.blocking_s, seconds_since(t0));
  }
  std::fill(buffer_.begin(), buffer_.end(), 0.0f);
}

void GradientReducer::begin_step() {
  for (Bucket& b : buckets_) {
    b.waiting = b.params.size();
    b.started = false;
  }
  std::fill(copied_.begin(), copied_.end(), false);
  next_start_ = 0;
  first_pending_ = 0;
  in_backward_ = true;
}

void GradientReducer::copy_in(size_t k) {
  if (copied_[k]) return;
  copied_[k] = true;
  Bucket& b = buckets_[bucket_of_[k]];
  float* dst = buffer_.data() + offset_[k];
  const size_t n = static_cast<size_t>(params_[k].numel());
  const Tensor g = params_[k].grad();
  const size_t flag = static_cast<size_t>(b.begin + b.numel) +
                      static_cast<size_t>(std::find(b.params.begin(), b.params.end(), k) - b.params.begin());
  if (g.defined()) {
    const Tensor c = g.is_contiguous() ? g : g.contiguous_copy();
    std::memcpy(dst, c.data<float>(), n * sizeof(float));
    buffer_[flag] = 1.0f;
  } else {
    std::fill(dst, dst + n, 0.0f);
    buffer_[flag] = 0.0f;
  }
  --b.waiting;
}

void GradientReducer::on_grad_ready(const TensorImpl& leaf) {
  const auto it = index_of_.find(&leaf);
  if (it == index_of_.end()) return;
  copy_in(it->second);
  start_ready_buckets(false);
  test_pending();
}

// One MPI_Test drives OpenMPI's whole progress engine (every outstanding
// collective), so testing the oldest pending bucket is enough; buckets
// complete in the order they were started.
void GradientReducer::test_pending() {
  while (first_pending_ < next_start_ && requests_[first_pending_].test()) {
    if (in_backward_) ++stats_.buckets_completed_in_backward;
    ++first_pending_;
  }
}

void GradientReducer::start_ready_buckets(bool all) {
  while (next_start_ < buckets_.size()) {
    Bucket& b = buckets_[next_start_];
    if (all)
      for (size_t k : b.params) copy_in(k);
    if (b.waiting > 0) return;
    requests_[next_start_] = group_.iallreduce_sum(buffer_.data() + b.begin, static_cast<size_t>(b.numel) + b.params.size());
    b.started = true;
    if (in_backward_) ++stats_.buckets_started_in_backward;
    ++next_start_;
  }
}

void GradientReducer::write_back(const Bucket& b) {
  const float scale = 1.0f / static_cast<float>(group_.size());
  for (size_t j = 0; j < b.params.size(); ++j) {
    const size_t k = b.params[j];
    if (buffer_[static_cast<size_t>(b.begin + b.numel) + j] == 0.0f) continue;  // no rank had a gradient
    TensorImpl& impl = params_[k].impl();
    if (!impl.grad || !Tensor(impl.grad).is_contiguous())
      impl.grad = Tensor::zeros(impl.shape, DType::f32).impl_ptr();
    float* dst = Tensor(impl.grad).data<float>();
    const float* src = buffer_.data() + offset_[k];
    for (int64_t i = 0, n = params_[k].numel(); i < n; ++i) dst[i] = src[i] * scale;
  }
}

void GradientReducer::finish() {
  in_backward_ = false;
  const auto t0 = std::chrono::steady_clock::now();
  start_ready_buckets(true);
  const auto t1 = std::chrono::steady_clock::now();
  group_.barrier();  // returns once every rank has finished its backward and started every bucket
  const auto t2 = std::chrono::steady_clock::now();
  for (size_t i = 0; i < buckets_.size(); ++i) {
    requests_[i].wait();
    write_back(buckets_[i]);
  }
  stats_.skew_s += std::chrono::duration<double>(t2 - t1).count();
  stats_.exposed_s += std::chrono::duration<double>(t1 - t0).count() + seconds_since(t2);
  ++stats_.steps;
}

void GradientReducer::gather() {
  int64_t ns[2] = {static_cast<int64_t>(stats_.skew_s * 1e9), static_cast<int64_t>(stats_.exposed_s * 1e9)};
  group_.allreduce_max(ns, 2);
  stats_.skew_s = static_cast<double>(ns[0]) * 1e-9, stats_.exposed_s = static_cast<double>(ns[1]) * 1e-9;
  int64_t counts[2] = {stats_.buckets_started_in_backward, stats_.buckets_completed_in_backward};
  group_.allreduce_sum(counts, 2);
  stats_.buckets_started_in_backward = counts[0], stats_.buckets_completed_in_backward = counts[1];
  ranks_in_stats_ = group_.size();
}

std::string GradientReducer::summary() const {
  const double steps = static_cast<double>(std::max<int64_t>(stats_.steps, 1));
  const double ms = 1e3 / steps, blocking = 1e3 * stats_.blocking_s, exposed = ms * stats_.exposed_s;
  const double bucket_steps = steps * static_cast<double>(std::max<size_t>(buckets_.size(), 1)) * ranks_in_stats_;
  char line[600];
  std::snprintf(line, sizeof line,
                "ddp: %d ranks, %zu gradient buckets (%.1f MiB); all-reduce per step: %.2f ms blocking (measured at "
                "start), %.2f ms exposed after the last rank's backward, so %.2f ms hidden behind backward; skew "
                "%.2f ms (waiting for the slowest rank's backward); buckets %.0f%% started, %.0f%% completed during "
                "backward",
                group_.size(), buckets_.size(), static_cast<double>(bytes()) / (1024.0 * 1024.0), blocking, exposed,
                std::max(0.0, blocking - exposed), ms * stats_.skew_s,
                100.0 * static_cast<double>(stats_.buckets_started_in_backward) / bucket_steps,
                100.0 * static_cast<double>(stats_.buckets_completed_in_backward) / bucket_steps);
  return line;
}

}  // namespace auxft::train
