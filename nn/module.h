// Module: the base of every layer in nn/. It owns no maths; it names tensors.
//
// A module registers, in order, its own parameters, its own buffers and its
// child modules. Enumeration follows PyTorch's state_dict order exactly: a
// module's own parameters, then its own buffers, then each child (recursively)
// in registration order. With the ultralytics child names this yields the
// ultralytics state-dict keys one to one ("model.0.conv.weight",
// "model.0.bn.running_var", "model.22.cv3.2.2.bias", ...).
//
// Contract:
//  - Registered tensors are members of the derived module (the registry keeps
//    pointers to them), so modules are neither copyable nor movable; hold them
//    by shared_ptr.
//  - Parameters are leaves; a trainable one has requires_grad set, a frozen one
//    (Detect's DFL weight) does not. Buffers never require grad.
//  - train(on) switches the whole subtree; forward code reads is_training().
//  - Module call: a module with a forward derives from ForwardModule<Sig>,
//    whose public non-virtual forward() opens the ModuleScope with the
//    module's name and then runs the protected virtual forward_impl(). The
//    body is reachable only through forward(), so every call, parent to
//    child, is scoped and tape dumps and errors (AUXFT_TRACE=1) name the
//    module path ("model.2.cv1.conv"). A root (empty name) adds no segment.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/autograd/tape.h"
#include "core/tensor.h"

namespace auxft::nn {

namespace frozen {
class Builder;   // nn/frozen/builder.h
enum class Act;  // nn/frozen/graph.h
}

using NamedTensor = std::pair<std::string, Tensor>;
using NamedTensors = std::vector<NamedTensor>;

// What load_state_dict found. In strict mode any missing, unexpected or
// mismatched entry is an error listing all of them; in partial mode only
// entries whose name and shape both match are copied and the rest reported.
struct LoadReport {
  struct Mismatch {
    std::string name;
    Shape expected, found;
  };
  std::vector<std::string> loaded;
  std::vector<std::string> missing;     // in the model, not in the file
  std::vector<std::string> unexpected;  // in the file, not in the model
  std::vector<Mismatch> mismatched;     // in both, with different shapes
  int64_t model_entries = 0;
  bool complete() const { return missing.empty() && unexpected.empty() && mismatched.empty(); }
  // "Transferred 319/355 items" followed by one line per skipped entry.
  std::string summary() const;
};

enum class LoadMode { strict, partial };

// A strict load's error lists the first 3 names of each kind (missing,
// unexpected, wrong shape) and counts the rest; verbose (the CLI's
// --verbose) lists every one. Process-wide.
void set_verbose_load_errors(bool verbose);
bool verbose_load_errors();

class Module {
 public:
  Module() = default;
  virtual ~Module() = default;
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;

  // Local name given by the parent ("0", "cv1", "bn"); empty for a root.
  const std::string& name() const { return name_; }
  // This module's trace scope, for a container the owner walks itself instead
  // of calling it (a ModuleList, or a Sequential whose every output it needs):
  //   const ModuleScope in_list = cv2->enter_scope();
  [[nodiscard]] ModuleScope enter_scope() const { return ModuleScope(name_); }

  // ---- mode ---------------------------------------------------------------
  void train(bool on = true);
  void eval() { train(false); }
  bool is_training() const { return training_; }

  // ---- enumeration (state-dict order) --------------------------------------
  NamedTensors named_parameters(bool trainable_only = false) const;
  NamedTensors named_buffers() const;
  NamedTensors state_dict() const;  // parameters and buffers, interleaved as torch does
  std::vector<std::pair<std::string, Module*>> named_modules() const;  // pre-order, root = ""
  int64_t num_parameters(bool trainable_only = false) const;

  // ---- state ----------------------------------------------------------------
  // Copies values from `entries` (any float dtype is converted to the
  // model's). strict: throws std::runtime_error naming every missing,
  // unexpected and wrong-shaped entry with expected and found shapes;
  // partial: copies what matches and returns (and, when print is set, prints
  // to stderr) the report.
  LoadReport load_state_dict(const NamedTensors& entries, LoadMode mode = LoadMode::strict,
                             const std::string& source = "state dict", bool print = true);
  // Converts every floating parameter and buffer to dt (i64 buffers stay).
  void to(DType dt);
  void zero_grad();
  // Marks every parameter of the subtree frozen or trainable (requires_grad
  // follows); frozen parameters still count and load, but are not returned by
  // named_parameters(true) nor bound by bind_parameters.
  void freeze(bool frozen = true);
  // Replaces the trainable parameters, in named_parameters(true) order, by
  // the given tensors (same shapes). Used by the gradient checks, whose
  // harness hands the function fresh leaf tensors on every call.
  void bind_parameters(const std::vector<Tensor>& leaves);

 protected:
  // Registration: `slot` must be a member of the derived module.
  void register_parameter(const std::string& name, Tensor* slot, bool trainable = true);
  void register_buffer(const std::string& name, Tensor* slot);
  template <typename M>
  std::shared_ptr<M> register_module(const std::string& name, std::shared_ptr<M> m) {
    static_cast<Module&>(*m).name_ = name;
    children_.emplace_back(name, m);
    return m;
  }
  const std::vector<std::pair<std::string, std::shared_ptr<Module>>>& children() const { return children_; }

 private:
  struct Slot {
    std::string name;
    Tensor* tensor;
    bool trainable;
  };
  template <typename F>
  void visit(const std::string& prefix, F&& f) const;  // f(full_name, const Slot&, bool is_param)

  std::string name_;
  bool training_ = true;
  std::vector<Slot> params_;
  std::vector<Slot> buffers_;
  std::vector<std::pair<std::string, std::shared_ptr<Module>>> children_;
};

// The module call (see the contract above). Sig is the forward signature,
// e.g. Tensor(const Tensor&); a derived module overrides forward_impl only.
template <typename Sig>
class ForwardModule;

template <typename R, typename... Args>
class ForwardModule<R(Args...)> : public Module {
 public:
  R forward(Args... args) {
    if (name().empty()) return forward_impl(std::forward<Args>(args)...);  // a root: no path segment
    const ModuleScope scope(name());
    return forward_impl(std::forward<Args>(args)...);
  }

 protected:
  virtual R forward_impl(Args... args) = 0;
};

// A module mapping one tensor to one tensor (Conv, C2f, SPPF, ...), so that
// Sequential can chain them.
using UnaryModule = ForwardModule<Tensor(const Tensor&)>;

// A unary module with a frozen form (nn/frozen/graph.h): emit() appends the
// module's inference nodes (BatchNorm folded) reading value x and returns
// the value it writes. It sits beside forward_impl in the module's file, so
// the topology is written once. Called through frozen::Builder::emit, which
// opens the module's path scope as forward() opens the trace scope.
class FreezableUnary {
 public:
  virtual ~FreezableUnary() = default;
  virtual int emit(frozen::Builder& b, int x) const = 0;
};

// Children named "0", "1", ... of any kind (torch.nn.ModuleList); the owner
// calls them. Used for the 23 layers of a YOLOv8 ("model.0" ... "model.22").
class ModuleList : public Module {
 public:
  void push_back(std::shared_ptr<Module> m);
  size_t size() const { return children().size(); }
};

// Children named "0", "1", ... applied in order (torch.nn.Sequential).
class Sequential : public UnaryModule, public FreezableUnary {
 public:
  void push_back(std::shared_ptr<UnaryModule> m);
  size_t size() const { return items_.size(); }
  UnaryModule& operator[](size_t i) const { return *items_[i]; }
  // Emits the items in order; throws std::logic_error naming an item without a frozen form.
  int emit(frozen::Builder& b, int x) const override;

 private:
  Tensor forward_impl(const Tensor& x) override;
  std::vector<std::shared_ptr<UnaryModule>> items_;
};

}  // namespace auxft::nn
