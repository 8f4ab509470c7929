// Builder: what a module's emit() writes its frozen nodes into (the graph
// counterpart of the module call in nn/module.h).
//
// emit(m, args...) opens m's name scope, like forward() opens the trace
// scope, and runs m.emit(*this, args...), so every node and every tensor
// lookup is named by the module path ("model.2.m.0.cv1"). A module reads
// its tensors with param("conv.weight", shape): the folded state dict's
// "<path>.conv.weight", checked against the shape the module itself has.
//
//   int Conv::emit(frozen::Builder& b, int x) const {
//     return b.add(frozen::Conv{b.param("conv.weight", ...), ...}, {x});
//   }
#pragma once

#include <map>
#include <string>
#include <utility>
#include <vector>

#include "nn/frozen/graph.h"
#include "nn/module.h"

namespace auxft::nn::frozen {

class Builder {
 public:
  // folded: a state dict whose Conv blocks have their BatchNorm folded into
  // P.conv.weight / P.conv.bias (export/fold_bn.h).
  explicit Builder(const NamedTensors& folded);

  // A new value read by nothing yet (the graph's input).
  int value() { return g_.num_values++; }
  // The tensor "<path>.<local>", which must have `shape`. Throws
  // std::runtime_error "frozen graph: missing tensor <name>" or naming the
  // tensor with its shape and the expected one.
  const Tensor& param(const std::string& local, const Shape& shape) const;
  // Appends a node reading `in`, named "<path>.<label>" (the path alone
  // when label is empty); returns the value it writes.
  int add(Op op, std::vector<int> in, const std::string& label = "");

  // The path scope of one module (a container walked by its owner enters
  // its own, as with Module::enter_scope).
  class Scope {
   public:
    Scope(Builder& b, const std::string& name);
    ~Scope();
    Scope(const Scope&) = delete;
    Scope& operator=(const Scope&) = delete;

   private:
    Builder& b_;
    size_t prev_len_;
  };
  [[nodiscard]] Scope enter(const std::string& name) { return Scope(*this, name); }

  // The module call for graphs: m.emit(*this, args...) inside m's scope.
  template <typename M, typename... A>
  auto emit(const M& m, A&&... args) {
    const Scope s(*this, m.name());
    return m.emit(*this, std::forward<A>(args)...);
  }

  const std::string& path() const { return path_; }
  Graph& graph() { return g_; }

 private:
  std::string path_;
  std::map<std::string, Tensor> tensors_;
  Graph g_;
};

}  // namespace auxft::nn::frozen
