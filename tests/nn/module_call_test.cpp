// Module call: every forward runs inside its module's trace scope, so tape
// nodes (dump_graph, AUXFT_TRACE=1) name the ultralytics module paths.
#include <gtest/gtest.h>

#include <set>
#include <sstream>
#include <string>

#include "core/autograd/tape.h"
#include "core/ops/ops.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"

namespace auxft::nn {
namespace {

// (module path, op) of every node of the graph below root.
std::set<std::pair<std::string, std::string>> path_ops(const Tensor& root) {
  std::set<std::pair<std::string, std::string>> out;
  std::istringstream in(dump_graph(root));
  std::string line;
  while (std::getline(in, line)) {
    const size_t a = line.find("  "), b = line.find("  ", a + 2);
    out.emplace(line.substr(0, a), line.substr(a + 2, b - a - 2));
  }
  return out;
}

Tensor sum_all(const std::vector<Tensor>& ts) {
  Tensor s = sum(ts[0]);
  for (size_t i = 1; i < ts.size(); ++i) s = add(s, sum(ts[i]));
  return s;
}

// Paths a node may carry: a registered module, SPPF's unregistered pool "m",
// or "-" (outside every module: the test's own sums).
std::set<std::string> allowed_paths(const YoloV8& m) {
  std::set<std::string> out{"-"};
  for (const auto& [path, mod] : m.named_modules()) {
    out.insert(path);
    if (dynamic_cast<SPPF*>(mod)) out.insert(path + ".m");
  }
  return out;
}

TEST(ModuleCall, every_conv_and_bn_of_yolov8n_records_its_own_path) {
  YoloV8 m({'n', 4, 3, true});
  Generator gen(5);
  const YoloV8Output out = m.forward(Tensor::rand({1, 3, 64, 64}, gen));
  const auto nodes = path_ops(add(sum_all(out.maps), sum_all(out.feats)));
  int convs = 0, bns = 0;
  for (const auto& [path, mod] : m.named_modules()) {
    if (path == "model.22.dfl.conv") continue;  // DFL reads its weight, never calls the conv
    if (dynamic_cast<Conv2d*>(mod)) {
      ++convs;
      EXPECT_TRUE(nodes.count({path, "conv2d"})) << path;
    } else if (dynamic_cast<BatchNorm2d*>(mod)) {
      ++bns;
      EXPECT_TRUE(nodes.count({path, "batch_norm_silu"})) << path;  // every BN is a Conv's, fused with its SiLU
    }
  }
  EXPECT_EQ(convs, 63);  // the 57 Conv blocks (one per BN) and the 6 biased 1x1 convs of the head
  EXPECT_EQ(bns, 57);
  const std::set<std::string> allowed = allowed_paths(m);
  for (const auto& [path, op] : nodes) EXPECT_TRUE(allowed.count(path)) << op << " at unknown path '" << path << "'";
  for (const auto& want : std::set<std::pair<std::string, std::string>>{{"model.2.m.0", "add"},
                                                                        {"model.2", "split"},
                                                                        {"model.2.cv1.conv", "conv2d"},
                                                                        {"model.2.cv1.bn", "batch_norm_silu"},
                                                                        {"model.9.m", "max_pool2d"},
                                                                        {"model.10", "upsample_nearest2d"},
                                                                        {"model.11", "concat"},
                                                                        {"model.22", "concat"},
                                                                        {"model.22.cv2.1.2", "conv2d"}})
    EXPECT_TRUE(nodes.count(want)) << want.first << "  " << want.second;
}

TEST(ModuleCall, eval_decode_runs_under_detect_and_dfl) {
  YoloV8 m({'n', 4, 3, true});
  m.eval();
  Generator gen(6);
  const YoloV8Output out = m.forward(Tensor::rand({1, 3, 64, 64}, gen));
  const auto nodes = path_ops(sum(out.y));
  EXPECT_TRUE(nodes.count({"model.22.dfl", "softmax"}));
  EXPECT_TRUE(nodes.count({"model.22", "sigmoid"}));
  EXPECT_TRUE(nodes.count({"model.22.cv3.0.0.bn", "batch_norm_silu"}));
  const std::set<std::string> allowed = allowed_paths(m);
  for (const auto& [path, op] : nodes) EXPECT_TRUE(allowed.count(path)) << op << " at unknown path '" << path << "'";
}

TEST(ModuleCall, a_root_adds_no_path_segment_inside_an_outer_scope) {
  Sequential root;  // unnamed: a root
  root.push_back(std::make_shared<Conv>(2, 3, 1, 1, nullptr));
  root.push_back(std::make_shared<Conv2d>(3, 2, 1));
  Generator gen(7);
  for (auto& [n, t] : root.named_parameters()) t.copy_(Tensor::rand(t.shape(), gen));
  Tensor y;
  {
    const ModuleScope outer("teacher");
    y = root.forward(Tensor::rand({1, 2, 4, 4}, gen));
  }
  const auto nodes = path_ops(sum(y));
  EXPECT_TRUE(nodes.count({"teacher.0.conv", "conv2d"}));
  EXPECT_TRUE(nodes.count({"teacher.0.bn", "batch_norm_silu"}));
  EXPECT_TRUE(nodes.count({"teacher.1", "conv2d"}));
  for (const auto& [path, op] : nodes) EXPECT_EQ(path.find(".."), std::string::npos) << op << " at " << path;
}

// The module call cannot be bypassed: forward() is public, the body
// (forward_impl) is not, so a parent cannot call a child outside its scope.
template <typename M, typename... A>
concept callable_body = requires(M& m, A... a) { m.forward_impl(a...); };
template <typename M, typename... A>
concept callable_entry = requires(M& m, A... a) { m.forward(a...); };
static_assert(callable_entry<Conv, Tensor> && !callable_body<Conv, Tensor>);
static_assert(callable_entry<C2f, Tensor> && !callable_body<C2f, Tensor>);
static_assert(callable_entry<Sequential, Tensor> && !callable_body<Sequential, Tensor>);
static_assert(callable_entry<Concat, std::vector<Tensor>> && !callable_body<Concat, std::vector<Tensor>>);
static_assert(callable_entry<Detect, std::vector<Tensor>> && !callable_body<Detect, std::vector<Tensor>>);
static_assert(callable_entry<YoloV8, Tensor> && !callable_body<YoloV8, Tensor>);
static_assert(callable_entry<Translator, std::vector<Tensor>, std::array<int64_t, 2>> &&
              !callable_body<Translator, std::vector<Tensor>, std::array<int64_t, 2>>);

}  // namespace
}  // namespace auxft::nn
