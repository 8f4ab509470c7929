// Building the frozen graph from the modules (see nn/frozen/freeze.h).
#include "nn/frozen/freeze.h"

#include "nn/frozen/builder.h"

namespace auxft::nn::frozen {
namespace {

// Liveness: the last node reading each value; outputs are never dropped.
void set_last_use(Graph& g) {
  const int end = static_cast<int>(g.nodes.size());
  g.last_use.assign(static_cast<size_t>(g.num_values), -1);
  for (int i = 0; i < end; ++i)
    for (int v : g.nodes[static_cast<size_t>(i)].in) g.last_use[static_cast<size_t>(v)] = i;
  for (int v : {g.feats[0], g.feats[1], g.feats[2], g.maps[0], g.maps[1], g.maps[2], g.r1})
    if (v >= 0) g.last_use[static_cast<size_t>(v)] = end;
}

}  // namespace

Graph freeze(const YoloV8& yolo, const Translator* translator, const NamedTensors& folded, int64_t oracle_patch) {
  Builder b(folded);
  Graph& g = b.graph();
  g.input = b.value();
  // The roots' own names are not part of their state-dict keys: call them directly.
  const YoloV8Values y = yolo.emit(b, g.input);
  g.detector_nodes = g.nodes.size();
  for (int l = 0; l < 3; ++l) {
    g.feats[static_cast<size_t>(l)] = y.feats[static_cast<size_t>(l)];
    g.maps[static_cast<size_t>(l)] = y.maps[static_cast<size_t>(l)];
  }
  const Detect& d = yolo.detect();
  g.nc = d.nc;
  g.reg_max = d.reg_max;
  g.strides = d.stride;
  g.oracle_patch = oracle_patch;
  const std::vector<int64_t> ch = yolo.feature_channels();
  g.feature_channels = {ch[0], ch[1], ch[2]};
  if (translator) {
    g.r1 = translator->emit(b, y.feats);
    g.r1_channels = translator->config().oracle_dim;
  }
  Graph out = std::move(g);
  set_last_use(out);
  return out;
}

}  // namespace auxft::nn::frozen
