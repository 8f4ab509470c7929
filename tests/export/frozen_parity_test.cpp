// The frozen model (BatchNorm folded, interpreter runtime) against the
// training graph (nn::YoloV8 in eval mode + nn::Translator): the decoded
// detections, the raw maps, P3-P5 and R1 agree within 1e-4, directly and
// through the exported file; the runtime records no tape and, once warm,
// takes every activation buffer from the allocator's cache. The ONNX graph,
// loaded by OpenCV 4.6's DNN module, matches both within 1e-4.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include <opencv2/dnn.hpp>

#include "core/allocator.h"
#include "core/autograd/grad_mode.h"
#include "core/random.h"
#include "export/export_model.h"
#include "export/fold_bn.h"
#include "export/onnx_writer.h"
#include "nn/safetensors.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "train/checkpoint.h"

#include "tests/support/temp_dirs.h"
#include "tests/support/tensor_compare.h"

namespace auxft::exporting {
namespace {

using auxft::testing::max_abs_diff;

struct Trained {
  std::shared_ptr<nn::YoloV8> yolo;
  std::shared_ptr<nn::Translator> tr;
  nn::NamedTensors state;
};

// A model whose BatchNorms have non-trivial statistics (the init's are the
// identity, which would make folding trivially right).
Trained make_model(nn::TranslatorVariant v, char scale = 'n',
                   nn::ResampleRule resample = nn::ResampleRule::reference) {
  Trained t;
  nn::YoloV8Options yo;
  yo.scale = scale;
  yo.nc = 7;
  yo.seed = 11;
  t.yolo = std::make_shared<nn::YoloV8>(yo);
  Generator g(17);
  for (auto& [k, x] : t.yolo->state_dict()) {
    if (k.find(".bn.") == std::string::npos || x.dtype() != DType::f32) continue;
    float* p = x.data<float>();
    for (int64_t i = 0; i < x.numel(); ++i) {
      const double u = g.uniform(0, 1);
      if (k.find("running_var") != std::string::npos || k.find("weight") != std::string::npos) p[i] = static_cast<float>(0.5 + u);
      else p[i] = static_cast<float>(0.2 * (u - 0.5));
    }
  }
  nn::TranslatorConfig tc;
  tc.variant = v;
  tc.resample = resample;
  const auto ch = t.yolo->feature_channels();
  tc.in_channels = {ch[0], ch[1], ch[2]};
  t.tr = std::make_shared<nn::Translator>(tc, &g);
  t.yolo->eval();
  t.tr->eval();
  t.state = t.yolo->state_dict();
  for (auto& kv : t.tr->state_dict()) t.state.push_back(kv);
  return t;
}

Tensor test_image(int64_t size, uint64_t seed) {
  Generator g(seed);
  return Tensor::rand({1, 3, size, size}, g, 0.0, 1.0);
}

void expect_parity(Trained& t, FrozenModel& fm, const Tensor& x, const char* what) {
  NoGradGuard ng;
  const nn::YoloV8Output ref = t.yolo->forward(x);
  const auto grid = std::array<int64_t, 2>{x.size(2) / 14, x.size(3) / 14};
  const Tensor r1 = t.tr->forward(ref.feats, grid)[0];
  const FrozenOutput out = fm.run(x);
  EXPECT_LE(max_abs_diff(out.y, ref.y), 1e-4) << what << " y";
  for (int l = 0; l < 3; ++l) {
    EXPECT_LE(max_abs_diff(out.maps[l], ref.maps[l]), 1e-4) << what << " map " << l;
    EXPECT_LE(max_abs_diff(out.feats[l], ref.feats[l]), 1e-4) << what << " feat " << l;
  }
  ASSERT_TRUE(out.r1.defined());
  EXPECT_LE(max_abs_diff(out.r1, r1), 1e-4) << what << " R1";
  std::printf("%s: max |frozen - training graph|: y %.3g, R1 %.3g\n", what, max_abs_diff(out.y, ref.y),
              max_abs_diff(out.r1, r1));
}

TEST(Export, FoldingMatchesBatchNormArithmetic) {
  // One conv: W = 2 (1x1, 1 -> 1), gamma 3, beta 1, mean 0.5, var 3 (eps 1e-3).
  nn::NamedTensors sd{{"p.conv.weight", Tensor::from_vector({2.0}, {1, 1, 1, 1})},
                      {"p.bn.weight", Tensor::from_vector({3.0}, {1})},
                      {"p.bn.bias", Tensor::from_vector({1.0}, {1})},
                      {"p.bn.running_mean", Tensor::from_vector({0.5}, {1})},
                      {"p.bn.running_var", Tensor::from_vector({3.0}, {1})},
                      {"other", Tensor::from_vector({7.0}, {1})}};
  const auto f = fold_batchnorm(sd);
  ASSERT_EQ(f.size(), 3u);
  const double s = 3.0 / std::sqrt(3.001);
  EXPECT_EQ(f[0].first, "p.conv.weight");
  EXPECT_NEAR(f[0].second.item(), 2.0 * s, 1e-6);
  EXPECT_EQ(f[1].first, "p.conv.bias");
  EXPECT_NEAR(f[1].second.item(), 1.0 - 0.5 * s, 1e-6);
  EXPECT_EQ(f[2].first, "other");
}

TEST(Export, FrozenMatchesTrainingGraph) {
  Trained t = make_model(nn::TranslatorVariant::k3x3);
  FoldedModel f;
  nn::NamedTensors keep;
  for (auto& kv : t.state)
    if (kv.first.find("num_batches_tracked") == std::string::npos && kv.first.find(".dfl.") == std::string::npos)
      keep.push_back(kv);
  f.tensors = fold_batchnorm(keep);
  f.metadata["nc"] = "7";
  FrozenModel fm(graph_from_folded(f));
  for (auto& kv : f.tensors) EXPECT_EQ(kv.first.find(".bn."), std::string::npos) << kv.first;
  expect_parity(t, fm, test_image(64, 1), "3x3 64x64");
  expect_parity(t, fm, test_image(96, 2), "3x3 96x96");
}

// yolov8s: twice the widths, the same repeats (1, 2, 2, 1 / 1); the graph
// comes from the modules of the scale its stem width names. The paper's
// resampling rule (mode from the size ratio) on the way.
TEST(Export, FrozenMatchesTrainingGraphScaleS) {
  Trained t = make_model(nn::TranslatorVariant::k5x5, 's', nn::ResampleRule::paper);
  nn::NamedTensors keep;
  for (auto& kv : t.state)
    if (kv.first.find("num_batches_tracked") == std::string::npos && kv.first.find(".dfl.") == std::string::npos)
      keep.push_back(kv);
  FrozenModel fm(build_frozen_graph(fold_batchnorm(keep), 7, nn::ResampleRule::paper));
  EXPECT_EQ(fm.feature_channels(), (std::array<int64_t, 3>{128, 256, 512}));
  expect_parity(t, fm, test_image(64, 5), "s 5x5 64x64");
}

TEST(Export, NonlinearTranslatorAndExportedFileRoundTrip) {
  Trained t = make_model(nn::TranslatorVariant::k3x3_nonlinear);
  const std::string dir = auxft::testing::process_temp_dir("auxft_export_parity").string();
  const std::string ckpt = dir + "/export_ckpt.safetensors", out = dir + "/export_model.auxft.safetensors";
  nn::NamedTensors with_colmap = t.state;
  with_colmap.emplace_back("colmap.fmap.weight", Tensor::zeros({3, 384, 1, 1}));
  train::save_model_checkpoint(ckpt, with_colmap,
                               {{"arch", "yolov8n"}, {"nc", "7"}, {"names", "a\nb\nc\nd\ne\nf\ng"}, {"imgsz", "64"},
                                {"translator", "3x3-nonlinear"}, {"resample", "reference"}, {"oracle_cache", "cache"}});
  const ExportSummary s = export_safetensors(ckpt, out);
  EXPECT_EQ(s.folded, 57);  // every Conv block of yolov8n (incl. the 6 Detect towers x 2)
  const nn::SafetensorsFile file = nn::read_safetensors(out);
  for (const auto& kv : file.tensors) {
    EXPECT_EQ(kv.first.find(".bn."), std::string::npos) << kv.first;
    EXPECT_EQ(kv.first.find("colmap"), std::string::npos) << kv.first;
  }
  EXPECT_EQ(file.metadata.at("format"), "auxft-frozen-1");
  EXPECT_EQ(file.metadata.at("translator"), "3x3-nonlinear");
  EXPECT_EQ(file.metadata.at("imgsz"), "64");
  EXPECT_EQ(file.metadata.at("strides"), "8,16,32");
  EXPECT_EQ(file.metadata.at("source_sha256").size(), 64u + std::string("").size());
  LoadedFrozen lf = load_frozen(out);
  expect_parity(t, lf.model, test_image(64, 3), "3x3-nonlinear via file");
}

TEST(Export, RuntimeRecordsNoTapeAndReusesBuffers) {
  Trained t = make_model(nn::TranslatorVariant::k1x1);
  nn::NamedTensors keep;
  for (auto& kv : t.state)
    if (kv.first.find("num_batches_tracked") == std::string::npos && kv.first.find(".dfl.") == std::string::npos)
      keep.push_back(kv);
  FoldedModel f{fold_batchnorm(keep), {{"nc", "7"}}, 0};
  FrozenModel fm(graph_from_folded(f));
  const Tensor x = test_image(64, 4);
  FrozenOutput a = fm.run(x);  // warm-up: fills the allocator's cache
  EXPECT_FALSE(a.y.requires_grad());
  EXPECT_TRUE(a.y.is_leaf());
  EXPECT_TRUE(a.r1.is_leaf());
  a = FrozenOutput{};
  const AllocatorStats before = allocator_stats();
  FrozenOutput b = fm.run(x);
  const AllocatorStats after = allocator_stats();
  EXPECT_EQ(after.system_allocs, before.system_allocs) << "activations should come from the cache";
  EXPECT_GT(after.cache_hits, before.cache_hits);
  // Without R1 the Translator does not run.
  EXPECT_FALSE(fm.run(x, false).r1.defined());
}

// Our ONNX graph, loaded by OpenCV's DNN module, against our runtime.
void expect_onnx_parity(nn::TranslatorVariant v, int64_t size, const char* what) {
  Trained t = make_model(v);
  nn::NamedTensors keep;
  for (auto& kv : t.state)
    if (kv.first.find("num_batches_tracked") == std::string::npos && kv.first.find(".dfl.") == std::string::npos)
      keep.push_back(kv);
  FrozenModel fm(build_frozen_graph(fold_batchnorm(keep), 7, nn::ResampleRule::reference));
  const std::string path =
      (auxft::testing::process_temp_dir("auxft_export_parity") / ("export_test_" + std::to_string(size) + ".onnx")).string();
  write_onnx(path, fm.graph(), size, size, {{"imgsz", std::to_string(size)}});
  cv::dnn::Net net = cv::dnn::readNetFromONNX(path);
  ASSERT_FALSE(net.empty());
  const Tensor x = test_image(size, 9);
  const int dims[4] = {1, 3, static_cast<int>(size), static_cast<int>(size)};
  cv::Mat blob(4, dims, CV_32F, x.data<float>());
  net.setInput(blob, "images");
  std::vector<cv::Mat> outs;
  net.forward(outs, std::vector<cv::String>{"output0", "r1"});
  ASSERT_EQ(outs.size(), 2u);
  const FrozenOutput ref = fm.run(x);
  auto compare = [&](const cv::Mat& m, const Tensor& r, const char* name) {
    ASSERT_EQ(static_cast<int64_t>(m.total()), r.numel()) << name;
    for (int d = 0; d < m.dims; ++d) EXPECT_EQ(m.size[d], r.size(d)) << name << " dim " << d;
    const float* p = m.ptr<float>();
    const auto rv = r.to_vector();
    double mx = 0, mag = 0;
    for (size_t i = 0; i < rv.size(); ++i) {
      mx = std::max(mx, std::fabs(static_cast<double>(p[i]) - rv[i]));
      mag = std::max(mag, std::fabs(rv[i]));
    }
    EXPECT_LE(mx, 1e-4) << what << " " << name;
    EXPECT_GT(mag, 0.0) << what << " " << name;
    std::printf("%s: max |OpenCV DNN - runtime| %s %.3g (max |value| %.3g)\n", what, name, mx, mag);
  };
  compare(outs[0], ref.y, "output0");
  compare(outs[1], ref.r1, "r1");
  // And against the training graph itself.
  NoGradGuard ng;
  const nn::YoloV8Output tg = t.yolo->forward(x);
  compare(outs[0], tg.y, "output0 vs training graph");
  compare(outs[1], t.tr->forward(tg.feats, {size / 14, size / 14})[0], "r1 vs training graph");
}

TEST(Export, OnnxLoadsInOpenCvAndMatches) {
  expect_onnx_parity(nn::TranslatorVariant::k3x3, 64, "onnx 3x3 64");
}

TEST(Export, OnnxNonlinearTranslator) {
  expect_onnx_parity(nn::TranslatorVariant::k3x3_nonlinear, 96, "onnx 3x3-nonlinear 96");
}

}  // namespace
}  // namespace auxft::exporting
