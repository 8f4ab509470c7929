// Optimizers over parameter groups, numerically as torch.optim:
//   Adam   (classic L2: g += wd * p, as the AuXFT reference uses it),
//   AdamW  (decoupled: p *= 1 - lr * wd),
//   SGD    (momentum, optional Nesterov, L2 weight decay).
// Parameters are leaf tensors with .grad; a parameter without a gradient is
// skipped (as torch). State (moments, step counts) is exposed by name so the
// trainer can checkpoint it and resume bit for bit.
//
// Storage: each slot kind (Adam's exp_avg and exp_avg_sq, SGD's
// momentum_buffer) lives in one flat allocation over all parameters of all
// groups (as llm.c's m and v), laid out at construction in group order; the
// per-parameter slots are views into it. The groups' parameter lists are
// therefore fixed at construction (lr and weight decay may change).
// Parameters and gradients stay where the engine puts them (the tape makes a
// fresh gradient per leaf, and a parameter without one must be skipped), so
// a step is one loop over the concatenated element ranges of the parameters
// that have a gradient, split evenly over the threads in one parallel region
// (llm.c's single update kernel), each element updated as torch does.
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

// What one step updates for one parameter that has a gradient: pointers to
// its data, gradient and first two slots (null past the optimizer's slot
// kinds), all of `dtype`, and its group's lr and weight decay.
struct ParamUpdate {
  DType dtype;
  void* param;
  const void* grad;
  void* slot0;
  void* slot1;
  int64_t numel;
  double lr, weight_decay;
};

class Optimizer {
 public:
  // slot_names: the per-parameter state kinds of this optimizer, in the order
  // slot() indexes them.
  Optimizer(std::vector<ParamGroup> groups, std::vector<std::string> slot_names);
  virtual ~Optimizer() = default;
  virtual void step() = 0;
  void zero_grad();
  std::vector<ParamGroup>& groups() { return groups_; }
  const std::vector<ParamGroup>& groups() const { return groups_; }
  int64_t steps_taken() const { return steps_; }

  // Named state tensors ("<group>.<index>.<slot>", sorted by name) plus the
  // step counter, for checkpoints. Only slots a step has used (or a loaded
  // state held) are listed, as torch lists only the parameters it stepped.
  std::vector<std::pair<std::string, Tensor>> state() const;
  // Restores what state() returned (values converted to the parameters'
  // dtype); throws naming a missing or mis-shaped entry, changing nothing.
  void load_state(const std::vector<std::pair<std::string, Tensor>>& state);

 protected:
  // Slot `kind` (an index into slot_names) of parameter `index` of `group`:
  // a view into that kind's flat buffer, zero until first used.
  Tensor& slot(size_t group, size_t index, size_t kind);
  // The step's items in group order (marking their slots used); throws for a
  // non-floating parameter or a gradient of another dtype, and as check_layout.
  std::vector<ParamUpdate> step_items();
  // Throws std::logic_error when the groups' parameter lists no longer match
  // the layout made at construction; step() calls it first.
  void check_layout() const;
  std::vector<ParamGroup> groups_;
  int64_t steps_ = 0;

 private:
  size_t flat_index(size_t group, size_t index) const;
  std::vector<std::string> slot_names_;
  std::vector<size_t> group_start_;          // flat index of each group's first parameter, then the count
  std::vector<std::vector<Tensor>> slots_;   // [kind][flat index]: views into one buffer per kind
  std::vector<std::vector<bool>> used_;      // [kind][flat index]: listed by state()
  // Entries a loaded state held under slot names this optimizer does not
  // use; kept and listed again by state(), never read.
  std::map<std::string, Tensor> foreign_;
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
