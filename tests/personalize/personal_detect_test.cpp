// `auxft personalize detect` runs the same predict pipeline as `auxft detect`
// (export/predict.h), with the AuXFT letterbox (auxft.md §6.2) instead of
// ultralytics'. Where the two letterboxes make the same canvas (an image
// whose long side is imgsz: no resize, the same centred padding) the
// personalizer's boxes, classes and scores are detect's, in the image's
// pixels; the Personalizer refuses an input prepared another way.
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgproc.hpp>

#include "export/detector.h"
#include "export/predict.h"
#include "nn/yolo/yolov8.h"
#include "personalize/personalizer.h"
#include "train/checkpoint.h"
#include "tests/support/error_message.h"
#include "tests/support/temp_dirs.h"

namespace auxft::personalize {
namespace {

namespace fs = std::filesystem;

// yolov8n, 2 classes, class biases 0 (scores near 0.5: plenty of detections
// at 0.25) and box biases peaked on DFL bin 1 (boxes of about 2 strides, most
// inside the image: the untrained uniform DFL gives 15-stride boxes that
// every image clips to its border, which would hide the way back).
void set_head_biases(nn::NamedTensors& state) {
  for (auto& [k, t] : state) {
    if (k.find("model.22.cv3.") == 0 && k.find(".2.bias") != std::string::npos) t.fill_(0.0);
    if (k.find("model.22.cv2.") == 0 && k.find(".2.bias") != std::string::npos) {
      t.fill_(0.0);
      for (int side = 0; side < 4; ++side) t.data<float>()[side * 16 + 1] = 10.0f;
    }
  }
}

std::string write_model() {
  const fs::path dir = fs::path(::testing::TempDir()) / ("personal_detect_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  auxft::testing::remove_at_exit(dir);
  nn::YoloV8 yolo({'n', 2, 4, true});
  nn::NamedTensors state = yolo.state_dict();
  set_head_biases(state);
  const std::string path = (dir / "model.safetensors").string();
  train::save_model_checkpoint(path, state, {{"arch", "yolov8n"}, {"nc", "2"}, {"imgsz", "64"}, {"names", "cat\ndog"}});
  return path;
}

cv::Mat test_image(int w, int h) {
  cv::Mat img(h, w, CV_8UC3, cv::Scalar(40, 90, 160));
  cv::circle(img, {w / 3, h / 2}, h / 4, cv::Scalar(0, 0, 255), cv::FILLED);
  cv::rectangle(img, {w / 2, h / 5}, {w - 4, h - 6}, cv::Scalar(255, 255, 0), cv::FILLED);
  return img;
}

TEST(PersonalDetect, BoxesEqualDetectsWhereTheLetterboxesAgree) {
  const auto model = exporting::load_detector(write_model());
  PrototypeStore store;  // empty: every detection keeps its coarse name
  FeatureOptions fo;
  fo.kind = FeatureKind::last;
  Personalizer p(*model, fo, store, 64);
  // 64x64: the canvas is the image; 64x48 and 48x64: padded by 8 on two sides, boxes shifted back.
  for (const auto& [w, h] : {std::pair{64, 64}, std::pair{64, 48}, std::pair{48, 64}}) {
    const cv::Mat img = test_image(w, h);
    const std::vector<PersonalDetection> personal = p.detect(exporting::prepare_input(img, p.input_options()), 0.25f, 0.7f);
    exporting::PipelineOptions po;  // what `auxft detect --imgsz 64` runs
    po.input = {exporting::InputStyle::ultralytics, 64, false};
    po.nms.conf = 0.25f;
    po.nms.iou = 0.7f;
    const std::vector<nn::Detection> detect = exporting::predict_image(*model, img, po).dets;
    ASSERT_GT(detect.size(), 0u) << w << "x" << h;
    ASSERT_EQ(personal.size(), detect.size()) << w << "x" << h;
    int inside = 0;  // boxes the way back moves without clipping
    for (const nn::Detection& d : detect) inside += d.y1 > 0 && d.y2 < h && d.x1 > 0 && d.x2 < w;
    EXPECT_GT(inside, 0) << w << "x" << h;
    for (size_t i = 0; i < detect.size(); ++i) {
      const nn::Detection &a = personal[i].det, &b = detect[i];
      EXPECT_EQ(a.cls, b.cls) << i;
      EXPECT_FLOAT_EQ(a.conf, b.conf) << i;
      EXPECT_FLOAT_EQ(a.x1, b.x1) << i;
      EXPECT_FLOAT_EQ(a.y1, b.y1) << i;
      EXPECT_FLOAT_EQ(a.x2, b.x2) << i;
      EXPECT_FLOAT_EQ(a.y2, b.y2) << i;
      EXPECT_TRUE(a.x2 <= w && a.y2 <= h) << i;
      EXPECT_EQ(personal[i].fine, kNoFine);
      EXPECT_EQ(personal[i].label, model->names()[static_cast<size_t>(b.cls)]);
    }
  }
}

TEST(PersonalDetect, AnInputPreparedAnotherWayIsRefused) {
  const auto model = exporting::load_detector(write_model());
  PrototypeStore store;
  FeatureOptions fo;
  fo.kind = FeatureKind::last;
  Personalizer p(*model, fo, store, 64);
  const cv::Mat img = test_image(64, 48);
  const std::string what = auxft::testing::error_message<std::invalid_argument>([&] {
    p.detect(exporting::prepare_input(img, {exporting::InputStyle::ultralytics, 64, false}));
  });
  EXPECT_NE(what.find("prepared with input_options()"), std::string::npos) << what;
  EXPECT_THROW(p.enroll(exporting::prepare_input(img, {exporting::InputStyle::auxft_eval, 96, false}), {1, 1, 9, 9}, "x", 0),
               std::invalid_argument);
}

}  // namespace
}  // namespace auxft::personalize
