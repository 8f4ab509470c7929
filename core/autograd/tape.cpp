#include "core/autograd/tape.h"

#include <cstdio>
#include <cstdlib>
#include <algorithm>
#include <cstring>
#include <deque>
#include <stdexcept>
#include <unordered_map>

#include "core/autograd/grad_mode.h"
#include "core/kernels/parallel.h"
#include "core/ops/ops.h"

namespace auxft {

namespace {
thread_local bool g_grad_enabled = true;
thread_local std::string g_module_path;
thread_local GradReadyHook g_grad_ready;
}  // namespace

GradReadyHookGuard::GradReadyHookGuard(GradReadyHook hook) : previous_(std::move(g_grad_ready)) {
  g_grad_ready = std::move(hook);
}
GradReadyHookGuard::~GradReadyHookGuard() { g_grad_ready = std::move(previous_); }

bool grad_enabled() { return g_grad_enabled; }
void set_grad_enabled(bool on) { g_grad_enabled = on; }

ModuleScope::ModuleScope(const std::string& name) : prev_len_(g_module_path.size()) {
  if (!g_module_path.empty()) g_module_path += '.';
  g_module_path += name;
}
ModuleScope::~ModuleScope() { g_module_path.resize(prev_len_); }
const std::string& ModuleScope::current() { return g_module_path; }

bool needs_grad(std::initializer_list<const Tensor*> inputs) {
  if (!g_grad_enabled) return false;
  for (const Tensor* t : inputs)
    if (t && t->defined() && t->requires_grad()) return true;
  return false;
}

bool needs_grad(const std::vector<Tensor>& inputs) {
  if (!g_grad_enabled) return false;
  for (const Tensor& t : inputs)
    if (t.defined() && t.requires_grad()) return true;
  return false;
}

void record(const std::shared_ptr<Node>& node, OpId op, const std::vector<const Tensor*>& inputs,
            const std::vector<Tensor*>& outputs) {
  node->op = op;
  node->module_path = g_module_path;
  node->inputs.reserve(inputs.size());
  for (const Tensor* t : inputs) {
    InputMeta meta;
    if (t && t->defined()) {
      meta.shape = t->shape();
      meta.dtype = t->dtype();
      if (t->requires_grad()) {
        if (t->grad_fn()) {
          meta.edge.fn = t->grad_fn();
          meta.edge.output_nr = t->impl().output_nr;
        } else {
          meta.edge.leaf = t->impl_ptr();
        }
      }
    }
    node->inputs.push_back(std::move(meta));
  }
  for (size_t k = 0; k < outputs.size(); ++k) {
    TensorImpl& impl = outputs[k]->impl();
    impl.requires_grad = true;
    impl.grad_fn = node;
    impl.output_nr = static_cast<int>(k);
    node->output_shapes.push_back(impl.shape);
    node->output_dtypes.push_back(impl.dtype);
  }
}

namespace {

// Nodes reachable from the roots, each with the number of edges that point
// at it from other reachable nodes (its consumers). Iterative DFS.
std::unordered_map<Node*, int> count_dependencies(const std::vector<std::shared_ptr<Node>>& roots) {
  std::unordered_map<Node*, int> deps;
  std::vector<Node*> stack;
  for (auto& r : roots)
    if (deps.try_emplace(r.get(), 0).second) stack.push_back(r.get());
  while (!stack.empty()) {
    Node* n = stack.back();
    stack.pop_back();
    for (const InputMeta& in : n->inputs) {
      Node* m = in.edge.fn.get();
      if (!m) continue;
      auto [it, inserted] = deps.try_emplace(m, 0);
      it->second++;
      if (inserted) stack.push_back(m);
    }
  }
  return deps;
}

// Kahn's algorithm over the reachable graph: a node runs once all its
// consumers have added their contribution to its output gradients.
std::vector<std::shared_ptr<Node>> backward_order(const std::vector<std::shared_ptr<Node>>& roots) {
  auto deps = count_dependencies(roots);
  std::vector<std::shared_ptr<Node>> order;
  std::deque<std::shared_ptr<Node>> ready;
  for (auto& r : roots)
    if (deps[r.get()] == 0 && std::find(ready.begin(), ready.end(), r) == ready.end())
      ready.push_back(r);
  while (!ready.empty()) {
    std::shared_ptr<Node> n = ready.front();
    ready.pop_front();
    order.push_back(n);
    for (const InputMeta& in : n->inputs) {
      if (!in.edge.fn) continue;
      if (--deps[in.edge.fn.get()] == 0) ready.push_back(in.edge.fn);
    }
  }
  return order;
}

// How many edges of the ordered nodes point at each leaf (for GradReadyHook).
std::unordered_map<TensorImpl*, int> count_leaf_consumers(const std::vector<std::shared_ptr<Node>>& order) {
  std::unordered_map<TensorImpl*, int> consumers;
  for (const auto& n : order)
    for (const InputMeta& in : n->inputs)
      if (in.edge.leaf) ++consumers[in.edge.leaf.get()];
  return consumers;
}

// A zero-filled gradient buffer, the memset split over the threads: these
// are activation-sized, and zeroing them serially measured 2.3-2.8 % of a
// 2-thread training step's CPU time on the main thread alone.
Tensor zero_grad_buffer(const Shape& shape, DType dtype) {
  Tensor t = Tensor::empty(shape, dtype);
  // Items of 16 KiB; parallel from 256 KiB (the cost unit is ~4 bytes).
  constexpr int64_t kChunk = 16 * 1024;
  const int64_t bytes = t.numel() * static_cast<int64_t>(dtype_size(dtype));
  char* p = static_cast<char*>(t.raw_data());
  parallel_for((bytes + kChunk - 1) / kChunk, kChunk / 4, [&](int64_t lo, int64_t hi) {
    std::memset(p + lo * kChunk, 0, static_cast<size_t>(std::min(bytes, hi * kChunk) - lo * kChunk));
  });
  return t;
}

Tensor& grad_slot_for(const InputMeta& in, Tensor& scratch) {
  if (in.edge.fn) {
    Tensor& g = in.edge.fn->out_grads.at(in.edge.output_nr);
    if (!g.defined()) g = zero_grad_buffer(in.shape, in.dtype);
    return g;
  }
  TensorImpl& leaf = *in.edge.leaf;
  if (!leaf.grad) leaf.grad = zero_grad_buffer(leaf.shape, leaf.dtype).impl_ptr();
  scratch = Tensor(leaf.grad);
  return scratch;
}

}  // namespace

void run_backward(const Tensor& root, const Tensor& dout) {
  run_backward(std::vector<Tensor>{root}, std::vector<Tensor>{dout});
}

void run_backward(const std::vector<Tensor>& roots, const std::vector<Tensor>& douts) {
  if (roots.size() != douts.size())
    throw std::invalid_argument("backward: " + std::to_string(roots.size()) + " outputs but " +
                                std::to_string(douts.size()) + " cotangents");
  NoGradGuard no_grad;  // backward kernels record nothing
  std::vector<std::shared_ptr<Node>> root_fns;
  std::vector<Tensor> seeds;
  for (size_t k = 0; k < roots.size(); ++k) {
    const Tensor& root = roots[k];
    if (!root.defined()) throw std::invalid_argument("backward: undefined tensor");
    if (!root.requires_grad())
      throw std::invalid_argument("backward: tensor does not require grad (no graph recorded)");
    if (douts[k].shape() != root.shape())
      shape_error("backward", "cotangent shape " + shape_str(douts[k].shape()) +
                                  " does not match output shape " + shape_str(root.shape()));
    Tensor seed = douts[k].to(root.dtype());
    if (root.is_leaf()) {  // d(root)/d(root): accumulate straight into the leaf
      TensorImpl& leaf = root.impl();
      if (!leaf.grad) leaf.grad = Tensor::zeros(leaf.shape, leaf.dtype).impl_ptr();
      Tensor g(leaf.grad);
      g.copy_(add(g, seed));
      continue;
    }
    if (root.grad_fn()->released)
      throw std::runtime_error("backward: the graph below '" + std::string(root.grad_fn()->name()) +
                               "' was already freed by an earlier backward()");
    root_fns.push_back(root.grad_fn());
    seeds.push_back(seed);
  }
  if (root_fns.empty()) return;
  auto order = backward_order(root_fns);
  if (std::getenv("AUXFT_TRACE")) {
    for (auto& n : order)
      std::fprintf(stderr, "%s  %s  %s\n", n->module_path.empty() ? "-" : n->module_path.c_str(),
                   n->name(), op_file(n->op));
  }
  for (auto& n : order) n->out_grads.assign(n->output_shapes.size(), Tensor());
  std::unordered_map<TensorImpl*, int> leaf_consumers;
  if (g_grad_ready) leaf_consumers = count_leaf_consumers(order);
  for (size_t k = 0, j = 0; k < roots.size(); ++k) {
    if (roots[k].is_leaf()) continue;
    Tensor& slot = root_fns[j]->out_grads[roots[k].impl().output_nr];
    slot = slot.defined() ? add(slot, seeds[j]) : seeds[j];
    ++j;
  }

  for (auto& n : order) {
    if (n->released)
      throw std::runtime_error(std::string("backward: node '") + n->name() +
                               "' was already freed by an earlier backward()");
    bool any = false;
    for (const Tensor& g : n->out_grads) any = any || g.defined();
    if (any) {
      std::vector<Tensor> scratch(n->inputs.size());
      std::vector<Tensor> dinp(n->inputs.size());
      for (size_t i = 0; i < n->inputs.size(); ++i)
        if (n->inputs[i].needs_grad()) dinp[i] = grad_slot_for(n->inputs[i], scratch[i]);
      n->backward(n->out_grads, dinp);
    }
    if (g_grad_ready)
      for (const InputMeta& in : n->inputs)
        if (in.edge.leaf && --leaf_consumers[in.edge.leaf.get()] == 0) g_grad_ready(*in.edge.leaf);
    // Free this node's part of the graph right away.
    n->out_grads.clear();
    n->release_saved();
    n->inputs.clear();
    n->released = true;
  }
}

std::string dump_graph(const Tensor& root) {
  if (!root.defined() || !root.grad_fn()) return "";
  std::string out;
  for (auto& n : backward_order({root.grad_fn()})) {
    out += (n->module_path.empty() ? "-" : n->module_path);
    out += "  ";
    out += n->name();
    out += "  ";
    out += op_file(n->op);
    out += '\n';
  }
  return out;
}

}  // namespace auxft
