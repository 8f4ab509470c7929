// The frozen graph as the modules emit it (nn/frozen/*): each node kind holds
// only its own parameters (checked at compile time), the graph of yolov8n /
// yolov8m has the hand-counted nodes of each kind with and without a
// Translator, every exported tensor is read by exactly one conv node under
// its own name (so expected_frozen_shapes and the graph agree), and the
// graph reports the model's facts (widths, nc, Translator, R1 channels,
// parameters) as data.
#include <gtest/gtest.h>

#include <map>
#include <set>
#include <type_traits>

#include "export/fold_bn.h"
#include "export/frozen_model.h"
#include "nn/frozen/freeze.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "tests/support/error_message.h"

namespace auxft::exporting {
namespace {

namespace fz = nn::frozen;

// ---- each node kind's parameters are its own (compile time) ----------------
// The number of fields of an aggregate: the longest brace list it accepts.
struct AnyField {
  template <typename T>
  operator T() const;  // unevaluated only
};
template <typename T, typename... F>
constexpr size_t field_count() {
  if constexpr (requires { T{F{}..., AnyField{}}; }) return field_count<T, F..., AnyField>();
  else return sizeof...(F);
}

static_assert(std::variant_size_v<fz::Op> == 7, "conv, maxpool, upsample, concat, slice, add, resample");
static_assert(field_count<fz::Conv>() == 5, "conv: weight, bias, stride, pad, act");
static_assert(field_count<fz::MaxPool>() == 1 && std::is_same_v<decltype(fz::MaxPool::k), int64_t>, "maxpool: k");
static_assert(field_count<fz::Upsample>() == 1 && std::is_same_v<decltype(fz::Upsample::scale), int64_t>,
              "upsample: scale");
static_assert(std::is_empty_v<fz::Concat> && std::is_empty_v<fz::Add>, "concat and add have no parameters");
static_assert(field_count<fz::Slice>() == 2 && sizeof(fz::Slice) == 2 * sizeof(int64_t), "slice: c0, len");
static_assert(field_count<fz::Resample>() == 2, "resample: rule, level");

TEST(FrozenGraph, EachKindVisitsToItsOwnName) {
  const std::vector<fz::Op> ops{fz::Conv{}, fz::MaxPool{}, fz::Upsample{}, fz::Concat{},
                                fz::Slice{}, fz::Add{},     fz::Resample{}};
  std::vector<std::string> names;
  for (const fz::Op& op : ops) names.emplace_back(fz::op_name(op));
  EXPECT_EQ(names, (std::vector<std::string>{"conv", "maxpool", "upsample", "concat", "slice", "add", "resample"}));
}

// ---- the graph the modules emit ------------------------------------------------
struct Model {
  std::shared_ptr<nn::YoloV8> yolo;
  std::shared_ptr<nn::Translator> tr;
  nn::NamedTensors folded;  // zeros of the exported names and shapes
};

// Shape-only modules and zero tensors with the names and shapes an export
// has (as export/checkpoint_model.h's expected_frozen_shapes: the modules'
// state dict without num_batches_tracked and the DFL, BatchNorms folded).
Model shape_only(char scale, int64_t nc, const std::string& translator) {
  Model m;
  nn::YoloV8Options yo;
  yo.scale = scale;
  yo.nc = nc;
  yo.init = false;
  m.yolo = std::make_shared<nn::YoloV8>(yo);
  nn::NamedTensors state = m.yolo->state_dict();
  if (translator != "none") {
    nn::TranslatorConfig tc;
    tc.variant = nn::parse_translator_variant(translator);
    const auto ch = m.yolo->feature_channels();
    tc.in_channels = {ch[0], ch[1], ch[2]};
    m.tr = std::make_shared<nn::Translator>(tc);
    for (auto& kv : m.tr->state_dict()) state.push_back(kv);
  }
  nn::NamedTensors kept;
  for (auto& kv : state)
    if (kv.first.find("num_batches_tracked") == std::string::npos && kv.first.find(".dfl.") == std::string::npos)
      kept.push_back(kv);
  for (const auto& [name, shape] : folded_shapes(kept)) m.folded.emplace_back(name, Tensor::zeros(shape));
  return m;
}

fz::Graph freeze(const Model& m) { return fz::freeze(*m.yolo, m.tr.get(), m.folded); }

std::map<std::string, int> kind_counts(const fz::Graph& g) {
  std::map<std::string, int> n;
  for (const fz::Node& node : g.nodes) ++n[fz::op_name(node.op)];
  return n;
}

// yolov8n (repeats 1, 2, 2, 1 in the backbone, 1 in the head): 57 Conv
// blocks (7 plain layers, 8 C2f x (cv1, cv2), 10 Bottlenecks x 2, SPPF x 2,
// Detect 3 levels x 4) + 6 Detect output convs = 63 convs; 8 C2f x 2
// slices; 6 shortcut adds (Bottlenecks of layers 2, 4, 6, 8); concats: 8
// C2f + SPPF + layers 11, 14, 17, 20 + 3 Detect maps = 16; 3 pools, 2 upsamples.
const std::map<std::string, int> kYolov8nKinds{{"conv", 63}, {"slice", 16}, {"add", 6},
                                               {"concat", 16}, {"maxpool", 3}, {"upsample", 2}};

TEST(FrozenGraph, Yolov8nHasTheHandCountedNodes) {
  const fz::Graph g = freeze(shape_only('n', 7, "none"));
  EXPECT_EQ(kind_counts(g), kYolov8nKinds);
  EXPECT_EQ(g.nodes.size(), 106u);
  EXPECT_EQ(g.detector_nodes, 106u);
  EXPECT_EQ(g.num_values, 107);  // the image + one per node
  EXPECT_EQ(g.r1, -1);
  // Outputs: P3 is layer 15's C2f (its cv2), the maps the Detect concats.
  EXPECT_EQ(g.nodes[static_cast<size_t>(g.feats[0] - 1)].name, "model.15.cv2");
  EXPECT_EQ(g.nodes[static_cast<size_t>(g.feats[2] - 1)].name, "model.21.cv2");
  EXPECT_EQ(g.nodes[static_cast<size_t>(g.maps[1] - 1)].name, "model.22.cat1");
  EXPECT_EQ(g.nodes.back().name, "model.22.cat2");
}

TEST(FrozenGraph, Yolov8nWithTranslatorAddsItsNodesLast) {
  // 3x3: per level one conv and one resample, then R2 and R1: 8 more nodes.
  const fz::Graph g = freeze(shape_only('n', 7, "3x3"));
  std::map<std::string, int> want = kYolov8nKinds;
  want["conv"] += 3;
  want["resample"] = 3;
  want["add"] += 2;
  EXPECT_EQ(kind_counts(g), want);
  EXPECT_EQ(g.nodes.size(), 114u);
  EXPECT_EQ(g.detector_nodes, 106u);
  EXPECT_EQ(g.nodes.back().name, "R1");
  EXPECT_EQ(g.r1, g.nodes.back().out);
  // P5 first (the order exports have always had), each level resampled after its conv.
  std::vector<std::string> tail;
  for (size_t i = g.detector_nodes; i < g.nodes.size(); ++i) tail.push_back(g.nodes[i].name);
  EXPECT_EQ(tail, (std::vector<std::string>{"fmap3", "resample3", "fmap2", "resample2", "fmap1", "resample1", "R2", "R1"}));
  // The non-linear variant: two convs per level, the first with ReLU.
  const fz::Graph nl = freeze(shape_only('n', 7, "3x3-nonlinear"));
  EXPECT_EQ(nl.nodes.size(), 117u);
  const auto& first = std::get<fz::Conv>(nl.nodes[nl.detector_nodes].op);
  EXPECT_EQ(nl.nodes[nl.detector_nodes].name, "fmap13");
  EXPECT_EQ(first.act, fz::Act::relu);
  EXPECT_EQ(std::get<fz::Conv>(nl.nodes[nl.detector_nodes + 1].op).act, fz::Act::none);
}

TEST(FrozenGraph, Yolov8mRepeatsComeFromTheModules) {
  // Repeats 2, 4, 4, 2 in the backbone and 2 in the head: 20 Bottlenecks
  // (40 convs) + 16 C2f convs + 7 + 2 (SPPF) + 18 (Detect) = 83 convs, 12 adds.
  const fz::Graph g = freeze(shape_only('m', 3, "none"));
  std::map<std::string, int> want = kYolov8nKinds;
  want["conv"] = 83;
  want["add"] = 12;
  EXPECT_EQ(kind_counts(g), want);
  EXPECT_EQ(g.feature_channels, (std::array<int64_t, 3>{192, 384, 576}));
}

TEST(FrozenGraph, ReadsEveryExportedTensorOnceByItsName) {
  for (const char* tr : {"none", "1x1", "3x3", "5x5", "3x3-nonlinear"}) {
    const Model m = shape_only('s', 5, tr);
    const fz::Graph g = freeze(m);
    std::map<std::string, const Tensor*> by_name;
    for (const auto& [k, t] : m.folded) by_name[k] = &t;
    std::set<std::string> read;
    for (const fz::Node& n : g.nodes) {
      const auto* c = std::get_if<fz::Conv>(&n.op);
      if (!c) continue;
      // A Conv block (SiLU) reads <path>.conv.{weight,bias}, a plain Conv2d <path>.weight [, .bias].
      const std::string p = n.name + (c->act == fz::Act::silu ? ".conv." : ".");
      ASSERT_TRUE(by_name.count(p + "weight")) << tr << ": " << n.name;
      EXPECT_TRUE(by_name[p + "weight"]->raw_data() == c->weight.raw_data()) << p << "weight";
      EXPECT_TRUE(read.insert(p + "weight").second) << p << "weight read twice";
      if (c->bias.defined()) {
        ASSERT_TRUE(by_name.count(p + "bias")) << tr << ": " << n.name;
        EXPECT_TRUE(by_name[p + "bias"]->raw_data() == c->bias.raw_data()) << p << "bias";
        EXPECT_TRUE(read.insert(p + "bias").second) << p << "bias read twice";
      }
    }
    std::set<std::string> exported;
    for (const auto& kv : m.folded) exported.insert(kv.first);
    EXPECT_EQ(read, exported) << tr;
  }
}

TEST(FrozenGraph, ReportsTheModelAsData) {
  const Model m = shape_only('s', 5, "5x5");
  const FrozenModel fm(freeze(m));
  EXPECT_EQ(fm.nc(), 5);
  EXPECT_EQ(fm.feature_channels(), (std::array<int64_t, 3>{128, 256, 512}));
  EXPECT_TRUE(fm.has_translator());
  EXPECT_EQ(fm.r1_channels(), 384);
  int64_t detector = 0, all = 0;
  for (const auto& [k, t] : m.folded) {
    all += t.numel();
    if (k.rfind("model.", 0) == 0) detector += t.numel();
  }
  EXPECT_EQ(fm.num_parameters(false), detector);
  EXPECT_EQ(fm.num_parameters(true), all);
  EXPECT_GT(all, detector);
  const FrozenModel plain(freeze(shape_only('n', 2, "none")));
  EXPECT_FALSE(plain.has_translator());
  EXPECT_EQ(plain.r1_channels(), 0);
  EXPECT_EQ(plain.feature_channels(), (std::array<int64_t, 3>{64, 128, 256}));
}

TEST(FrozenGraph, BuildFromTensorsFindsScaleAndTranslator) {
  // build_frozen_graph reads the scale from the stem and the variant from the fmap kernels.
  const Model m = shape_only('s', 4, "1x1");
  const FrozenGraph g = build_frozen_graph(m.folded, 4, nn::ResampleRule::paper);
  EXPECT_EQ(g.feature_channels, (std::array<int64_t, 3>{128, 256, 512}));
  EXPECT_EQ(g.nodes.size(), 114u);
  const auto& r = std::get<fz::Resample>(g.nodes[g.detector_nodes + 1].op);
  EXPECT_EQ(r.rule, nn::ResampleRule::paper);
  EXPECT_EQ(r.level, 2);
  EXPECT_EQ(std::get<fz::Conv>(g.nodes[g.detector_nodes].op).weight.size(2), 1);
}

TEST(FrozenGraph, MissingOrWrongTensorIsNamed) {
  Model m = shape_only('n', 7, "3x3");
  for (auto& [k, t] : m.folded)
    if (k == "model.4.m.1.cv2.conv.weight") t = Tensor::zeros({32, 32, 1, 1});
  const std::string wrong = auxft::testing::error_message<std::runtime_error>([&] { freeze(m); });
  EXPECT_NE(wrong.find("model.4.m.1.cv2.conv.weight has shape [32, 32, 1, 1], expected [32, 32, 3, 3]"),
            std::string::npos)
      << wrong;
  nn::NamedTensors less;
  for (auto& kv : shape_only('n', 7, "3x3").folded)
    if (kv.first != "fmap2.weight") less.push_back(kv);
  m.folded = less;
  const std::string missing = auxft::testing::error_message<std::runtime_error>([&] { freeze(m); });
  EXPECT_NE(missing.find("frozen graph: missing tensor fmap2.weight"), std::string::npos) << missing;
  const std::string stem = auxft::testing::error_message<std::runtime_error>(
      [&] { build_frozen_graph({{"model.0.conv.weight", Tensor::zeros({24, 3, 3, 3})}}, 7, nn::ResampleRule::reference); });
  EXPECT_NE(stem.find("model.0.conv.weight has shape [24, 3, 3, 3]"), std::string::npos) << stem;
}

}  // namespace
}  // namespace auxft::exporting
