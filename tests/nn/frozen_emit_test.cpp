// emit() beside forward: the frozen graph a YOLOv8 + Translator emits has
// one conv node per conv2d its forward records on the tape, at the same
// module path (a Conv block's node is its path, the tape's conv2d its
// ".conv" child), and one add per shortcut or residual add.
#include <gtest/gtest.h>

#include <set>
#include <sstream>
#include <string>

#include "core/autograd/tape.h"
#include "core/ops/ops.h"
#include "nn/frozen/freeze.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"

namespace auxft::nn {
namespace {

// The module paths of the tape nodes of `op` below root (dump_graph lines "<path>  <op>  <file>").
std::multiset<std::string> tape_paths(const Tensor& root, const std::string& op) {
  std::multiset<std::string> out;
  std::istringstream in(dump_graph(root));
  std::string line;
  while (std::getline(in, line)) {
    const size_t a = line.find("  "), b = line.find("  ", a + 2);
    if (line.substr(a + 2, b - a - 2) == op) out.insert(line.substr(0, a));
  }
  return out;
}

// Zeros with the names and shapes of the folded state dict (each Conv block gains P.conv.bias).
NamedTensors folded_zeros(const NamedTensors& state) {
  NamedTensors out;
  for (const auto& [k, t] : state) {
    if (k.find(".bn.") != std::string::npos || k.find("num_batches_tracked") != std::string::npos) continue;
    out.emplace_back(k, Tensor::zeros(t.shape()));
    const std::string w = ".conv.weight";
    if (k.size() > w.size() && k.compare(k.size() - w.size(), w.size(), w) == 0)
      out.emplace_back(k.substr(0, k.size() - 6) + "bias", Tensor::zeros({t.size(0)}));
  }
  return out;
}

TEST(FrozenEmit, NodesAreTheForwardsOpsAtTheSamePaths) {
  YoloV8 yolo({'n', 4, 3, true});
  TranslatorConfig tc;
  tc.variant = TranslatorVariant::k3x3_nonlinear;
  tc.in_channels = {64, 128, 256};
  Generator gen(5);
  Translator tr(tc, &gen);
  const YoloV8Output out = yolo.forward(Tensor::rand({1, 3, 64, 64}, gen));
  const Tensor r1 = tr.forward(out.feats, {4, 4})[0];
  Tensor root = add(sum(r1), sum(out.maps[0]));
  for (int l = 1; l < 3; ++l) root = add(root, sum(out.maps[static_cast<size_t>(l)]));

  NamedTensors state = yolo.state_dict();
  for (auto& kv : tr.state_dict()) state.push_back(kv);
  const frozen::Graph g = frozen::freeze(yolo, &tr, folded_zeros(state));
  std::multiset<std::string> conv_paths, add_paths;
  for (const frozen::Node& n : g.nodes) {
    if (const auto* c = std::get_if<frozen::Conv>(&n.op)) conv_paths.insert(c->act == frozen::Act::silu ? n.name + ".conv" : n.name);
    if (std::holds_alternative<frozen::Add>(n.op)) add_paths.insert(n.name);
  }
  EXPECT_EQ(conv_paths, tape_paths(root, "conv2d"));
  EXPECT_EQ(conv_paths.size(), 63u + 6u);
  // The tape's adds: Bottleneck shortcuts at the Bottleneck's path, R2 and R1
  // at the Translator's (root, "-"), plus the test's own three sums ("-").
  std::multiset<std::string> tape_adds;
  for (const std::string& p : tape_paths(root, "add")) tape_adds.insert(p == "-" ? p : p + ".add");
  add_paths.erase("R1");
  add_paths.erase("R2");
  for (int i = 0; i < 5; ++i) add_paths.insert("-");
  EXPECT_EQ(add_paths, tape_adds);
}

}  // namespace
}  // namespace auxft::nn
