// Define-by-run reverse-mode autograd.
//
// Every op that sees an input requiring grad (and grad mode on) creates a
// Node subclass holding what its backward needs, and links it to its inputs
// through Edges. Tensor::backward() walks the graph in reverse topological
// order (Kahn's algorithm, no recursion, so deep graphs cannot overflow the
// stack), calls each Node's backward once, and frees the graph as it goes.
//
// THE CONTRACT of Node::backward (R2 in STYLE.md):
//   backward(dout, dinp) computes the gradient of dot(output_k, dout[k])
//   summed over the node's outputs k, with respect to each input i, and ADDS
//   it into dinp[i]. dinp[i] is a contiguous tensor of input i's logical
//   shape and dtype, already holding earlier contributions (other consumers,
//   or a leaf's accumulated .grad); it is undefined when input i needs no
//   gradient, and backward must then skip it. dout[k] is contiguous with
//   output k's shape; for nodes with several outputs it may be undefined
//   (no gradient reached that output), which means zero.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/ops/registry.h"
#include "core/tensor.h"

namespace auxft {

struct Edge {
  std::shared_ptr<Node> fn;            // producer of the input, or null
  int output_nr = 0;                   // which output of fn
  std::shared_ptr<TensorImpl> leaf;    // the input itself when it is a leaf requiring grad
};

struct InputMeta {
  Shape shape;
  DType dtype = DType::f32;
  Edge edge;
  bool needs_grad() const { return edge.fn != nullptr || edge.leaf != nullptr; }
};

struct Node {
  virtual ~Node() = default;
  virtual void backward(const std::vector<Tensor>& dout, std::vector<Tensor>& dinp) = 0;
  // Drops saved tensors once backward has run (graph freed after backward).
  virtual void release_saved() {}

  OpId op = OpId::Add;
  std::string module_path;  // innermost ModuleScope when the node was made
  std::vector<InputMeta> inputs;
  std::vector<Shape> output_shapes;
  std::vector<DType> output_dtypes;
  bool released = false;

  // Engine scratch: gradients of this node's outputs during a backward pass.
  std::vector<Tensor> out_grads;

  const char* name() const { return op_name(op); }
};

// True when an op whose inputs are these must record a node.
bool needs_grad(std::initializer_list<const Tensor*> inputs);
bool needs_grad(const std::vector<Tensor>& inputs);

// Links node to its inputs (records their shapes and edges) and attaches it
// to its outputs (sets requires_grad and grad_fn). Call after the outputs are
// computed. Works for any number of inputs/outputs.
void record(const std::shared_ptr<Node>& node, OpId op, const std::vector<const Tensor*>& inputs,
            const std::vector<Tensor*>& outputs);

// Convenience for the common one-output case.
template <typename N>
std::shared_ptr<N> record_node(OpId op, std::initializer_list<const Tensor*> inputs, Tensor& out) {
  auto node = std::make_shared<N>();
  record(node, op, std::vector<const Tensor*>(inputs), {&out});
  return node;
}

// Runs reverse mode from root with cotangent dout (same shape as root).
void run_backward(const Tensor& root, const Tensor& dout);
// Several roots at once (as torch.autograd.backward(tensors, grad_tensors)):
// the gradient of sum_k dot(roots[k], douts[k]).
void run_backward(const std::vector<Tensor>& roots, const std::vector<Tensor>& douts);

// Called by run_backward on this thread with each leaf that requires grad as
// soon as its gradient is final (every node of the graph that consumes it has
// run; its .grad may be undefined when no gradient reached it), while the rest
// of the backward pass is still to run. For data-parallel training, which
// starts reducing finished gradients while backward goes on (train/ddp_reducer.h).
// Installed for the guard's lifetime; without one nothing is counted.
using GradReadyHook = std::function<void(TensorImpl& leaf)>;
class GradReadyHookGuard {
 public:
  explicit GradReadyHookGuard(GradReadyHook hook);
  ~GradReadyHookGuard();
  GradReadyHookGuard(const GradReadyHookGuard&) = delete;
  GradReadyHookGuard& operator=(const GradReadyHookGuard&) = delete;

 private:
  GradReadyHook previous_;
};

// Names the module in whose forward nodes are created (for tape dumps and
// errors): ModuleScope s("model.2.cv1"); nests with '.'.
class ModuleScope {
 public:
  explicit ModuleScope(const std::string& name);
  ~ModuleScope();
  ModuleScope(const ModuleScope&) = delete;
  ModuleScope& operator=(const ModuleScope&) = delete;
  static const std::string& current();

 private:
  size_t prev_len_;
};

// The backward order of the graph below root, one line per node:
// "<module path>  <op>  <file>". Printed by run_backward when AUXFT_TRACE=1.
std::string dump_graph(const Tensor& root);

}  // namespace auxft
