// The one detection interface (export/detector.h): a training checkpoint
// loads into the eager backend, its `auxft export` file into the frozen one;
// both report the same facts (class count, names, imgsz, feature widths, R1
// channels), give the same y, P3-P5 and R1 within the eager-vs-frozen 1e-4
// (relative to the output's scale),
// and the predict pipeline (export/predict.h) finds the same detections
// through either. load_detector, which `auxft detect` now uses, refuses
// out-of-bounds metadata by name before allocating.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "core/autograd/grad_mode.h"
#include "core/random.h"
#include "export/detector.h"
#include "export/detector_eager.h"
#include "export/detector_frozen.h"
#include "export/export_model.h"
#include "export/predict.h"
#include "nn/layers.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "train/checkpoint.h"
#include "tests/support/error_message.h"
#include "tests/support/tensor_compare.h"
#include "tests/support/temp_dirs.h"

namespace auxft::exporting {
namespace {

namespace fs = std::filesystem;

using auxft::testing::max_abs_diff;

// max |a - b| / max(1, max |a|): the eager-vs-frozen 1e-4 (frozen_parity_test)
// on the output's own scale. This model's maps reach ~10^2 (its outputs depend
// on the input), where float32 sums in another order differ by ~10^-3.
double max_rel_diff(const Tensor& a, const Tensor& b) {
  double scale = 1;
  for (double v : a.to_vector()) scale = std::max(scale, std::fabs(v));
  return max_abs_diff(a, b) / scale;
}

struct Files {
  std::string checkpoint, exported;
};

// A distilled yolov8n (nc 5, 3x3 Translator) saved as a training checkpoint
// and exported. Its BatchNorm statistics are those of a random batch (so
// that the output depends on the input: the init's identity statistics give
// a net whose maps barely change with it), with gamma and beta off their
// init (folding the identity would be trivially right). Built once per process.
const Files& files() {
  static const Files f = [] {
    const fs::path dir = fs::path(::testing::TempDir()) / ("detector_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    auxft::testing::remove_at_exit(dir);
    nn::YoloV8Options yo;
    yo.nc = 5;
    yo.seed = 7;
    nn::YoloV8 yolo(yo);
    Generator g(13);
    for (auto& [name, m] : yolo.named_modules())
      if (auto* bn = dynamic_cast<nn::BatchNorm2d*>(m)) {
        bn->momentum = 1.0;  // running statistics := this batch's
        for (Tensor* t : {&bn->weight, &bn->bias}) {
          float* p = t->data<float>();
          for (int64_t i = 0; i < t->numel(); ++i)
            p[i] = static_cast<float>(t == &bn->weight ? 0.5 + g.uniform(0, 1) : 0.2 * (g.uniform(0, 1) - 0.5));
        }
      }
    {
      NoGradGuard ng;
      yolo.train();
      yolo.forward(Tensor::rand({2, 3, 64, 64}, g, 0.0, 1.0));
    }
    nn::NamedTensors state = yolo.state_dict();
    // Tame the class convs: scores spread around 0.5 on every level, not
    // saturated (ties at score 1.0 would let NMS keep either of two boxes).
    for (auto& [k, t] : state) {
      if (k.rfind("model.22.cv3.", 0) != 0) continue;
      if (k.find(".2.bias") != std::string::npos) t.fill_(0.0);
      if (k.find(".2.weight") == std::string::npos) continue;
      float* p = t.data<float>();
      for (int64_t i = 0; i < t.numel(); ++i) p[i] *= 0.05f;
    }
    nn::TranslatorConfig tc;
    const auto ch = yolo.feature_channels();
    tc.in_channels = {ch[0], ch[1], ch[2]};
    nn::Translator tr(tc, &g);
    for (auto& kv : tr.state_dict()) state.push_back(kv);
    Files r;
    r.checkpoint = (dir / "model.safetensors").string();
    r.exported = (dir / "model.auxft.safetensors").string();
    train::save_model_checkpoint(r.checkpoint, state,
                                 {{"arch", "yolov8n"}, {"nc", "5"}, {"imgsz", "64"}, {"translator", "3x3"},
                                  {"resample", "reference"}, {"names", "cup\npen"}});
    export_safetensors(r.checkpoint, r.exported);
    return r;
  }();
  return f;
}

TEST(Detector, EagerAndFrozenReportTheSameFactsAsData) {
  const auto eager = load_detector(files().checkpoint), frozen = load_detector(files().exported);
  ASSERT_NE(dynamic_cast<EagerDetector*>(eager.get()), nullptr);
  ASSERT_NE(dynamic_cast<FrozenDetector*>(frozen.get()), nullptr);
  for (const Detector* d : {eager.get(), frozen.get()}) {
    EXPECT_EQ(d->path(), d == eager.get() ? files().checkpoint : files().exported);
    EXPECT_EQ(d->arch(), "yolov8n");
    EXPECT_EQ(d->nc(), 5);
    EXPECT_EQ(d->names(), (std::vector<std::string>{"cup", "pen", "class2", "class3", "class4"}));
    EXPECT_EQ(d->imgsz(), 64);
    EXPECT_EQ(d->feature_channels(), (std::array<int64_t, 3>{64, 128, 256}));
    EXPECT_TRUE(d->has_translator());
    EXPECT_EQ(d->r1_channels(), 384);
    EXPECT_EQ(d->grid(64), (std::array<int64_t, 2>{4, 4}));
    EXPECT_EQ(d->info().translator_variant, "3x3");
  }
  // Folding drops the BatchNorms, not the Translator's convolutions.
  EXPECT_LT(frozen->num_parameters(false), eager->num_parameters(false));
  EXPECT_EQ(frozen->num_parameters(true) - frozen->num_parameters(false),
            eager->num_parameters(true) - eager->num_parameters(false));
}

TEST(Detector, EagerAndFrozenGiveTheSameOutputs) {
  const auto eager = load_detector(files().checkpoint), frozen = load_detector(files().exported);
  Generator g(3);
  for (int64_t S : {64, 96}) {
    const Tensor x = Tensor::rand({1, 3, S, S}, g, 0.0, 1.0);
    const DetectorOutput a = eager->forward(x, true), b = frozen->forward(x, true);
    EXPECT_EQ(a.y.shape(), (Shape{1, 4 + 5, (S / 8) * (S / 8) + (S / 16) * (S / 16) + (S / 32) * (S / 32)}));
    EXPECT_LE(max_rel_diff(a.y, b.y), 1e-4) << S;
    ASSERT_EQ(a.feats.size(), 3u);
    ASSERT_EQ(b.feats.size(), 3u);
    for (int l = 0; l < 3; ++l) EXPECT_LE(max_rel_diff(a.feats[l], b.feats[l]), 1e-4) << S << " P" << l + 3;
    ASSERT_TRUE(a.r1.defined());
    ASSERT_TRUE(b.r1.defined());
    EXPECT_EQ(a.r1.shape(), (Shape{1, 384, S / 14, S / 14}));
    EXPECT_LE(max_rel_diff(a.r1, b.r1), 1e-4) << S;
    // The outputs depend on the input far beyond the tolerance (else the parity would say little).
    EXPECT_GT(max_abs_diff(a.feats[0], eager->forward(Tensor::zeros({1, 3, S, S}), false).feats[0]), 1e-2) << S;
    // Without R1 neither runs the Translator.
    EXPECT_FALSE(eager->forward(x, false).r1.defined());
    EXPECT_FALSE(frozen->forward(x, false).r1.defined());
  }
}

// The detection of `dets` (not yet taken) with d's class, score within 1e-4
// and corners within 1e-2 px, or -1. Near-equal scores may swap places
// between the backends, so detections are matched, not compared by rank.
int find_match(const nn::Detection& d, const std::vector<nn::Detection>& dets, std::vector<bool>& taken) {
  for (size_t i = 0; i < dets.size(); ++i) {
    const nn::Detection& e = dets[i];
    const bool same = e.cls == d.cls && std::fabs(e.conf - d.conf) <= 1e-4f && std::fabs(e.x1 - d.x1) <= 1e-2f &&
                      std::fabs(e.y1 - d.y1) <= 1e-2f && std::fabs(e.x2 - d.x2) <= 1e-2f && std::fabs(e.y2 - d.y2) <= 1e-2f;
    if (same && !taken[i]) {
      taken[i] = true;
      return static_cast<int>(i);
    }
  }
  return -1;
}

TEST(Detector, ThePredictPipelineFindsTheSameDetectionsThroughBoth) {
  const auto eager = load_detector(files().checkpoint), frozen = load_detector(files().exported);
  cv::Mat img(90, 120, CV_8UC3, cv::Scalar(40, 90, 160));
  cv::circle(img, {40, 45}, 25, cv::Scalar(0, 0, 255), cv::FILLED);
  cv::rectangle(img, {70, 10}, {110, 80}, cv::Scalar(255, 255, 0), cv::FILLED);
  for (InputStyle style : {InputStyle::ultralytics, InputStyle::auxft_eval}) {
    PipelineOptions po;
    po.input = {style, 64, false};
    po.nms.conf = 0.25f;
    const ImagePrediction a = predict_image(*eager, img, po), b = predict_image(*frozen, img, po);
    EXPECT_EQ(a.input.x.shape(), (Shape{1, 3, 64, 64}));
    ASSERT_GT(a.dets.size(), 0u);
    ASSERT_LT(a.dets.size(), static_cast<size_t>(po.nms.max_det));  // the cap would cut near-ties arbitrarily
    ASSERT_EQ(a.dets.size(), b.dets.size());
    std::vector<bool> taken(b.dets.size(), false);
    for (const nn::Detection& d : a.dets) {
      EXPECT_GE(find_match(d, b.dets, taken), 0) << "cls " << d.cls << " conf " << d.conf << " at " << d.x1 << ", " << d.y1;
      // In the image's pixels, clipped to it.
      EXPECT_TRUE(d.x1 >= 0 && d.x2 <= 120 && d.y1 >= 0 && d.y2 <= 90);
    }
  }
}

TEST(Detector, AnInMemoryModelTakesItsFactsFromTheModules) {
  auto yolo = std::make_shared<nn::YoloV8>(nn::YoloV8Options{'s', 3, 0, true});
  yolo->train();
  EagerDetector d(yolo);
  EXPECT_FALSE(yolo->is_training());  // detection runs in eval mode
  EXPECT_EQ(d.arch(), "yolov8s");
  EXPECT_EQ(d.nc(), 3);
  EXPECT_EQ(d.names(), (std::vector<std::string>{"class0", "class1", "class2"}));
  EXPECT_EQ(d.feature_channels(), (std::array<int64_t, 3>{128, 256, 512}));
  EXPECT_FALSE(d.has_translator());
  EXPECT_EQ(d.r1_channels(), 0);
  EXPECT_EQ(d.num_parameters(true), yolo->num_parameters());
  EXPECT_EQ(d.path(), "");
}

// `auxft detect` loads through load_detector: a class count or a names index
// that would size an allocation is refused first, naming the file and key.
TEST(Detector, LoadRefusesHugeClassCountAndNameIndexNamingTheFile) {
  const fs::path dir = fs::path(::testing::TempDir()) / ("detector_bad_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  auxft::testing::remove_at_exit(dir);
  nn::YoloV8 yolo({'n', 2, 0, true});
  const std::string nc = (dir / "nc.safetensors").string(), names = (dir / "names.safetensors").string();
  train::save_model_checkpoint(nc, yolo.state_dict(), {{"auxft.nc", "1000000000000"}});
  train::save_model_checkpoint(names, yolo.state_dict(), {{"auxft.names", R"({"0": "a", "99999999999": "b"})"}});
  const std::string nc_error = auxft::testing::error_message<std::runtime_error>([&] { load_detector(nc); });
  EXPECT_NE(nc_error.find(nc + ": metadata auxft.nc '1000000000000'"), std::string::npos) << nc_error;
  const std::string names_error = auxft::testing::error_message<std::runtime_error>([&] { load_detector(names); });
  EXPECT_NE(names_error.find(names + ": metadata auxft.names '99999999999'"), std::string::npos) << names_error;
}

}  // namespace
}  // namespace auxft::exporting
