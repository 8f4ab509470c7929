// Whether ops record themselves on the tape (thread-local, like torch's).
#pragma once

namespace auxft {

bool grad_enabled();
void set_grad_enabled(bool on);

// Inference scope: nothing made inside records a node or keeps saved tensors.
class NoGradGuard {
 public:
  NoGradGuard() : prev_(grad_enabled()) { set_grad_enabled(false); }
  ~NoGradGuard() { set_grad_enabled(prev_); }
  NoGradGuard(const NoGradGuard&) = delete;
  NoGradGuard& operator=(const NoGradGuard&) = delete;

 private:
  bool prev_;
};

}  // namespace auxft
