// Builder (see nn/frozen/builder.h).
#include "nn/frozen/builder.h"

#include <stdexcept>

namespace auxft::nn::frozen {

Builder::Builder(const NamedTensors& folded) {
  for (const auto& [k, t] : folded) tensors_[k] = t;
}

const Tensor& Builder::param(const std::string& local, const Shape& shape) const {
  const std::string name = path_.empty() ? local : path_ + "." + local;
  auto it = tensors_.find(name);
  if (it == tensors_.end()) throw std::runtime_error("frozen graph: missing tensor " + name);
  if (it->second.shape() != shape)
    throw std::runtime_error("frozen graph: " + name + " has shape " + shape_str(it->second.shape()) + ", expected " +
                             shape_str(shape));
  return it->second;
}

int Builder::add(Op op, std::vector<int> in, const std::string& label) {
  Node n;
  n.op = std::move(op);
  n.in = std::move(in);
  n.out = value();
  n.name = label.empty() ? path_ : path_.empty() ? label : path_ + "." + label;
  g_.nodes.push_back(std::move(n));
  return g_.nodes.back().out;
}

Builder::Scope::Scope(Builder& b, const std::string& name) : b_(b), prev_len_(b.path_.size()) {
  if (name.empty()) return;  // a root adds no segment
  if (!b_.path_.empty()) b_.path_ += '.';
  b_.path_ += name;
}

Builder::Scope::~Scope() { b_.path_.resize(prev_len_); }

}  // namespace auxft::nn::frozen
