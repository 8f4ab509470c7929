// The frozen graph's small helpers (see nn/frozen/graph.h).
#include "nn/frozen/graph.h"

namespace auxft::nn::frozen {
namespace {

struct OpName {
  const char* operator()(const Conv&) const { return "conv"; }
  const char* operator()(const MaxPool&) const { return "maxpool"; }
  const char* operator()(const Upsample&) const { return "upsample"; }
  const char* operator()(const Concat&) const { return "concat"; }
  const char* operator()(const Slice&) const { return "slice"; }
  const char* operator()(const Add&) const { return "add"; }
  const char* operator()(const Resample&) const { return "resample"; }
};

}  // namespace

const char* op_name(const Op& op) { return std::visit(OpName{}, op); }

int64_t Graph::num_parameters(bool with_translator) const {
  const size_t end = with_translator ? nodes.size() : detector_nodes;
  int64_t n = 0;
  for (size_t i = 0; i < end; ++i)
    if (const Conv* c = std::get_if<Conv>(&nodes[i].op))
      n += c->weight.numel() + (c->bias.defined() ? c->bias.numel() : 0);
  return n;
}

}  // namespace auxft::nn::frozen
