// YOLOv8 structure: parameter counts (spec section 2.2, the yaml comments),
// state-dict names, order and shapes (spec section 2.1), initialisation
// (section 2.3).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

#include "core/autograd/tape.h"
#include "core/ops/ops.h"
#include "nn/yolo/yolov8.h"

namespace auxft::nn {
namespace {

YoloV8 shape_only(char scale, int64_t nc) { return YoloV8({scale, nc, 0, /*init=*/false}); }

TEST(YoloV8Structure, parameter_counts) {
  struct Want {
    char scale;
    int64_t nc, params;
  };
  // n/s/m/l/x with nc=80 are the counts in ultralytics' yolov8.yaml comments;
  // the nc=31 ones follow from the Detect widths (spec 2.2; s: c3 = 128 for
  // both class counts, so only the last 1x1 convs shrink: 3 * 129 * 49 fewer).
  const Want wants[] = {{'n', 80, 3157200}, {'n', 31, 3016893}, {'n', 1, 3011043}, {'s', 80, 11166560},
                        {'s', 31, 11147597}, {'m', 80, 25902640}, {'l', 80, 43691520}, {'x', 80, 68229648}};
  for (const Want& w : wants) {
    YoloV8 m({w.scale, w.nc, 0, false});
    EXPECT_EQ(m.num_parameters(), w.params) << "yolov8" << w.scale << " nc=" << w.nc;
    // Everything but the 16 frozen DFL weights trains.
    EXPECT_EQ(m.num_parameters(true), w.params - 16) << "yolov8" << w.scale << " nc=" << w.nc;
    std::printf("yolov8%c nc=%lld: %lld parameters, %lld trainable, %zu state-dict entries\n", w.scale,
                static_cast<long long>(w.nc), static_cast<long long>(m.num_parameters()),
                static_cast<long long>(m.num_parameters(true)), m.state_dict().size());
  }
}

TEST(YoloV8Structure, per_layer_counts_n80) {
  // Spec table 2.2 (layers 10, 11, 13, 14, 17, 20 hold nothing).
  const std::map<std::string, int64_t> want = {
      {"0", 464},      {"1", 4672},    {"2", 7360},    {"3", 18560},   {"4", 49664},   {"5", 73984},
      {"6", 197632},   {"7", 295424},  {"8", 460288},  {"9", 164608},  {"12", 148224}, {"15", 37248},
      {"16", 36992},   {"18", 123648}, {"19", 147712}, {"21", 493056}, {"22", 897664}};
  YoloV8 m = shape_only('n', 80);
  std::map<std::string, int64_t> got;
  for (const auto& [name, t] : m.named_parameters()) {
    const std::string layer = name.substr(6, name.find('.', 6) - 6);  // "model.<layer>."
    got[layer] += t.numel();
  }
  EXPECT_EQ(got, want);
  YoloV8 m31 = shape_only('n', 31);
  int64_t detect31 = 0;
  for (const auto& [name, t] : m31.named_parameters())
    if (name.rfind("model.22.", 0) == 0) detect31 += t.numel();
  EXPECT_EQ(detect31, 757357);
}

TEST(YoloV8Structure, state_dict_names_and_shapes_n80) {
  YoloV8 m = shape_only('n', 80);
  const NamedTensors sd = m.state_dict();
  ASSERT_EQ(sd.size(), 355u);
  EXPECT_EQ(m.named_parameters().size(), 184u);
  EXPECT_EQ(sd.front().first, "model.0.conv.weight");
  EXPECT_EQ(sd[1].first, "model.0.bn.weight");
  EXPECT_EQ(sd[2].first, "model.0.bn.bias");
  EXPECT_EQ(sd[3].first, "model.0.bn.running_mean");
  EXPECT_EQ(sd[4].first, "model.0.bn.running_var");
  EXPECT_EQ(sd[5].first, "model.0.bn.num_batches_tracked");
  EXPECT_EQ(sd.back().first, "model.22.dfl.conv.weight");
  std::map<std::string, Shape> shape;
  for (const auto& [n, t] : sd) shape[n] = t.shape();
  EXPECT_EQ(shape["model.0.bn.num_batches_tracked"], Shape{});
  EXPECT_EQ(sd[5].second.dtype(), DType::i64);

  // Spec table 2.1: every Conv prefix with its conv.weight shape.
  const std::vector<std::pair<std::string, Shape>> convs = {
      {"model.0", {16, 3, 3, 3}},           {"model.1", {32, 16, 3, 3}},          {"model.2.cv1", {32, 32, 1, 1}},
      {"model.2.cv2", {32, 48, 1, 1}},      {"model.2.m.0.cv1", {16, 16, 3, 3}},  {"model.2.m.0.cv2", {16, 16, 3, 3}},
      {"model.3", {64, 32, 3, 3}},          {"model.4.cv1", {64, 64, 1, 1}},      {"model.4.cv2", {64, 128, 1, 1}},
      {"model.4.m.0.cv1", {32, 32, 3, 3}},  {"model.4.m.1.cv2", {32, 32, 3, 3}},  {"model.5", {128, 64, 3, 3}},
      {"model.6.cv1", {128, 128, 1, 1}},    {"model.6.cv2", {128, 256, 1, 1}},    {"model.6.m.0.cv1", {64, 64, 3, 3}},
      {"model.6.m.1.cv2", {64, 64, 3, 3}},  {"model.7", {256, 128, 3, 3}},        {"model.8.cv1", {256, 256, 1, 1}},
      {"model.8.cv2", {256, 384, 1, 1}},    {"model.8.m.0.cv1", {128, 128, 3, 3}}, {"model.9.cv1", {128, 256, 1, 1}},
      {"model.9.cv2", {256, 512, 1, 1}},    {"model.12.cv1", {128, 384, 1, 1}},   {"model.12.cv2", {128, 192, 1, 1}},
      {"model.12.m.0.cv1", {64, 64, 3, 3}}, {"model.15.cv1", {64, 192, 1, 1}},    {"model.15.cv2", {64, 96, 1, 1}},
      {"model.15.m.0.cv2", {32, 32, 3, 3}}, {"model.16", {64, 64, 3, 3}},         {"model.18.cv1", {128, 192, 1, 1}},
      {"model.18.cv2", {128, 192, 1, 1}},   {"model.18.m.0.cv1", {64, 64, 3, 3}}, {"model.19", {128, 128, 3, 3}},
      {"model.21.cv1", {256, 384, 1, 1}},   {"model.21.cv2", {256, 384, 1, 1}},   {"model.21.m.0.cv2", {128, 128, 3, 3}},
      {"model.22.cv2.0.0", {64, 64, 3, 3}}, {"model.22.cv2.1.0", {64, 128, 3, 3}}, {"model.22.cv2.2.0", {64, 256, 3, 3}},
      {"model.22.cv2.0.1", {64, 64, 3, 3}}, {"model.22.cv2.2.1", {64, 64, 3, 3}}, {"model.22.cv3.0.0", {80, 64, 3, 3}},
      {"model.22.cv3.1.0", {80, 128, 3, 3}}, {"model.22.cv3.2.0", {80, 256, 3, 3}}, {"model.22.cv3.1.1", {80, 80, 3, 3}},
  };
  for (const auto& [p, w] : convs) {
    ASSERT_TRUE(shape.count(p + ".conv.weight")) << p;
    EXPECT_EQ(shape[p + ".conv.weight"], w) << p;
    const Shape c{w[0]};
    for (const char* bn : {".bn.weight", ".bn.bias", ".bn.running_mean", ".bn.running_var"})
      EXPECT_EQ(shape[p + bn], c) << p << bn;
    EXPECT_EQ(shape[p + ".bn.num_batches_tracked"], Shape{}) << p;
  }
  for (int i = 0; i < 3; ++i) {
    const std::string b = "model.22.cv2." + std::to_string(i) + ".2", c = "model.22.cv3." + std::to_string(i) + ".2";
    EXPECT_EQ(shape[b + ".weight"], (Shape{64, 64, 1, 1}));
    EXPECT_EQ(shape[b + ".bias"], Shape{64});
    EXPECT_EQ(shape[c + ".weight"], (Shape{80, 80, 1, 1}));
    EXPECT_EQ(shape[c + ".bias"], Shape{80});
  }
  EXPECT_EQ(shape["model.22.dfl.conv.weight"], (Shape{1, 16, 1, 1}));
  // 57 Conv modules, six entries each, plus 6 x 2 plain conv entries and the DFL.
  int bn_count = 0;
  for (const auto& [n, t] : sd) bn_count += n.size() > 19 && n.compare(n.size() - 19, 19, "num_batches_tracked") == 0;
  EXPECT_EQ(bn_count, 57);
  EXPECT_EQ(57 * 6 + 12 + 1, 355);
}

TEST(YoloV8Structure, registration_order) {
  YoloV8 m = shape_only('n', 80);
  std::vector<std::string> names;
  for (const auto& [n, t] : m.state_dict()) names.push_back(n);
  auto pos = [&](const std::string& n) { return std::find(names.begin(), names.end(), n) - names.begin(); };
  // C2f: cv1, cv2, then m.*; Detect: cv2, cv3, then dfl.
  EXPECT_LT(pos("model.2.cv1.conv.weight"), pos("model.2.cv2.conv.weight"));
  EXPECT_LT(pos("model.2.cv2.bn.num_batches_tracked"), pos("model.2.m.0.cv1.conv.weight"));
  EXPECT_LT(pos("model.22.cv2.2.2.bias"), pos("model.22.cv3.0.0.conv.weight"));
  EXPECT_LT(pos("model.22.cv3.2.2.bias"), pos("model.22.dfl.conv.weight"));
  EXPECT_EQ(names[pos("model.22.cv2.0.2.weight") + 1], "model.22.cv2.0.2.bias");
}

TEST(YoloV8Structure, nc31_class_branch) {
  YoloV8 m = shape_only('n', 31);
  std::map<std::string, Shape> shape;
  for (const auto& [n, t] : m.state_dict()) shape[n] = t.shape();
  const int64_t ch[] = {64, 128, 256};
  for (int i = 0; i < 3; ++i) {
    const std::string c = "model.22.cv3." + std::to_string(i);
    EXPECT_EQ(shape[c + ".0.conv.weight"], (Shape{64, ch[i], 3, 3}));
    EXPECT_EQ(shape[c + ".1.conv.weight"], (Shape{64, 64, 3, 3}));
    EXPECT_EQ(shape[c + ".2.weight"], (Shape{31, 64, 1, 1}));
    EXPECT_EQ(shape[c + ".2.bias"], Shape{31});
  }
}

TEST(YoloV8Structure, scaling_rules) {
  const YoloV8Scale n = yolov8_scale('n'), m = yolov8_scale('m'), x = yolov8_scale('x');
  EXPECT_EQ(yolov8_channels(64, n), 16);
  EXPECT_EQ(yolov8_channels(1024, n), 256);
  EXPECT_EQ(yolov8_channels(1024, m), 576);  // capped at 768 before the width
  EXPECT_EQ(yolov8_channels(1024, x), 640);
  EXPECT_EQ(yolov8_repeats(3, n), 1);
  EXPECT_EQ(yolov8_repeats(6, n), 2);
  EXPECT_EQ(yolov8_repeats(3, m), 2);
  EXPECT_EQ(yolov8_repeats(6, m), 4);
  EXPECT_EQ(yolov8_repeats(1, n), 1);
  EXPECT_THROW(yolov8_scale('q'), std::invalid_argument);
}

TEST(YoloV8Structure, fresh_model_initialisation) {
  YoloV8 m({'n', 80, 7, true});
  std::map<std::string, Tensor> sd;
  for (const auto& [n, t] : m.state_dict()) sd[n] = t;
  // Stride-probe side effect (spec 2.3): running_var 0.9, one tracked batch.
  EXPECT_FLOAT_EQ(static_cast<float>(sd["model.0.bn.running_var"].at({0})), 0.9f);
  EXPECT_EQ(sd["model.0.bn.num_batches_tracked"].item(), 1.0);
  EXPECT_EQ(sd["model.0.bn.running_mean"].at({3}), 0.0);
  EXPECT_EQ(sd["model.0.bn.weight"].at({3}), 1.0);
  // bias_init: box 1.0, class ln(5 / nc / (640 / s)^2).
  EXPECT_EQ(sd["model.22.cv2.1.2.bias"].at({5}), 1.0);
  EXPECT_NEAR(sd["model.22.cv3.0.2.bias"].at({0}), -11.5366, 1e-4);
  EXPECT_NEAR(sd["model.22.cv3.1.2.bias"].at({0}), -10.1503, 1e-4);
  EXPECT_NEAR(sd["model.22.cv3.2.2.bias"].at({0}), -8.7641, 1e-4);
  // Kaiming-uniform a = sqrt(5): |w| <= 1 / sqrt(fan_in).
  const std::vector<double> w = sd["model.1.conv.weight"].to_vector();
  double mx = 0;
  for (double v : w) mx = std::max(mx, std::abs(v));
  EXPECT_LE(mx, 1.0 / std::sqrt(16.0 * 9.0));
  EXPECT_GT(mx, 0.9 / std::sqrt(16.0 * 9.0));
  // DFL weight 0..15, frozen.
  const Tensor dfl = sd["model.22.dfl.conv.weight"];
  EXPECT_EQ(dfl.at({0, 15, 0, 0}), 15.0);
  EXPECT_FALSE(dfl.requires_grad());
  EXPECT_TRUE(sd["model.0.conv.weight"].requires_grad());
  EXPECT_FALSE(sd["model.0.bn.running_var"].requires_grad());
  // Seeded: same seed, same weights; another seed, other weights.
  YoloV8 same({'n', 80, 7, true}), other({'n', 80, 8, true});
  EXPECT_EQ(same.state_dict()[0].second.to_vector(), sd["model.0.conv.weight"].to_vector());
  EXPECT_NE(other.state_dict()[0].second.to_vector(), sd["model.0.conv.weight"].to_vector());
}

TEST(YoloV8Structure, mode_switch_reaches_every_module) {
  YoloV8 m = shape_only('n', 31);
  m.eval();
  for (const auto& [n, mod] : m.named_modules()) EXPECT_FALSE(mod->is_training()) << n;
  m.train();
  for (const auto& [n, mod] : m.named_modules()) EXPECT_TRUE(mod->is_training()) << n;
}

TEST(YoloV8Structure, tape_nodes_carry_the_module_path) {
  // R12: backward nodes name the module that made them (ultralytics paths).
  YoloV8 m({'n', 4, 3, true});
  Generator gen(2);
  const YoloV8Output out = m.forward(Tensor::rand({1, 3, 64, 96}, gen));
  ASSERT_EQ(out.maps.size(), 3u);
  EXPECT_EQ(out.maps[0].shape(), (Shape{1, 68, 8, 12}));
  EXPECT_EQ(out.maps[2].shape(), (Shape{1, 68, 2, 3}));
  EXPECT_EQ(out.feats[1].shape(), (Shape{1, 128, 4, 6}));
  EXPECT_FALSE(out.y.defined());  // training mode: raw maps only
  const std::string dump = dump_graph(sum(out.maps[0]));
  for (const char* line : {"model.2.m.0.cv1.conv  conv2d  core/ops/conv2d.cpp", "model.0.bn  batch_norm_silu",
                           "model.9.m  max_pool2d", "model.22.cv3.0.2  conv2d", "model.13  upsample_nearest2d",
                           "model.14  concat", "model.2  split"})
    EXPECT_NE(dump.find(line), std::string::npos) << line << " not in\n" << dump.substr(0, 2000);
  EXPECT_THROW(m.forward(Tensor::zeros({1, 3, 64, 80})), std::invalid_argument);  // 80 is not a multiple of 32
}

}  // namespace
}  // namespace auxft::nn
