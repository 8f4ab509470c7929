// Optimizers over parameter groups, numerically as torch.optim:
//   Adam   (classic L2: g += wd * p, as the AuXFT reference uses it),
//   AdamW  (decoupled: p *= 1 - lr * wd),
//   SGD    (momentum, optional Nesterov, L2 weight decay).
// Parameters are leaf tensors with .grad; a parameter without a gradient is
// skipped (as torch). State (moments, step counts) is exposed by name so the
// trainer can checkpoint it and resume bit for bit.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/tensor.h"

namespace auxft::train {

struct ParamGroup {
  std::string name;
  std::vector<Tensor> params;
  double lr = 1e-3;
  double weight_decay = 0.0;
  // The group's base values; schedules scale these (lr = base_lr * factor).
  double base_lr = 1e-3;
  double base_weight_decay = 0.0;
};

class Optimizer {
 public:
  explicit Optimizer(std::vector<ParamGroup> groups);
  virtual ~Optimizer() = default;
  virtual void step() = 0;
  void zero_grad();
  std::vector<ParamGroup>& groups() { return groups_; }
  const std::vector<ParamGroup>& groups() const { return groups_; }
  int64_t steps_taken() const { return steps_; }

  // Named state tensors ("<group>.<index>.<slot>") plus the step counter, for checkpoints.
  std::vector<std::pair<std::string, Tensor>> state() const;
  // Restores what state() returned; throws naming a missing or mis-shaped entry.
  void load_state(const std::vector<std::pair<std::string, Tensor>>& state);

 protected:
  // Per-parameter slots (e.g. exp_avg, exp_avg_sq); created lazily as zeros.
  Tensor& slot(size_t group, size_t index, const std::string& name, const Tensor& like);
  std::vector<ParamGroup> groups_;
  int64_t steps_ = 0;

 private:
  std::map<std::string, Tensor> slots_;  // node-based: references stay valid
};

struct AdamOptions {
  double beta1 = 0.937, beta2 = 0.999, eps = 1e-8;
  bool decoupled_weight_decay = false;  // true = AdamW
};

class Adam : public Optimizer {
 public:
  Adam(std::vector<ParamGroup> groups, AdamOptions opt = {});
  void step() override;

 private:
  AdamOptions opt_;
};

struct SgdOptions {
  double momentum = 0.937;
  bool nesterov = true;
};

class Sgd : public Optimizer {
 public:
  Sgd(std::vector<ParamGroup> groups, SgdOptions opt = {});
  void step() override;

 private:
  SgdOptions opt_;
};

// torch.nn.utils.clip_grad_norm_: scales all gradients by max_norm / (norm + 1e-6)
// when the global L2 norm exceeds max_norm. Returns the norm before clipping.
double clip_grad_norm(const std::vector<Tensor>& params, double max_norm);

}  // namespace auxft::train
