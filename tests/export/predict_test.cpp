// The inference path: letterbox geometry (ultralytics LetterBox), the input
// tensor (BGR -> RGB, /255), and the detect pipeline on a folder holding a
// corrupt image: the three kinds of output are written for the good images,
// the corrupt one is reported and skipped.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "core/npy.h"
#include "data/image.h"
#include "data/letterbox.h"
#include "data/names.h"
#include "export/detector_eager.h"
#include "export/predict.h"
#include "util/run_dir.h"
#include "tests/support/temp_dirs.h"

namespace auxft::data {
namespace {
namespace fs = std::filesystem;

// A fresh folder in this process's temp folder (removed at exit).
fs::path scratch_dir(const std::string& name) {
  const fs::path dir = auxft::testing::process_temp_dir("auxft_predict") / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}
using exporting::list_sources;
using exporting::PredictOptions;
using exporting::PredictSummary;

cv::Mat solid(int h, int w) { return cv::Mat(h, w, CV_8UC3, cv::Scalar(10, 20, 30)); }

TEST(Letterbox, square_padding_is_centred_and_rounded_as_ultralytics) {
  // 640x480 (w x h): no resize, 80 rows above and below.
  Letterboxed a = letterbox(solid(480, 640), 640, 640);
  EXPECT_EQ(a.image.rows, 640);
  EXPECT_EQ(a.image.cols, 640);
  EXPECT_EQ(a.top, 80);
  EXPECT_EQ(a.bottom, 80);
  EXPECT_EQ(a.left, 0);
  EXPECT_DOUBLE_EQ(a.ratio_h, 1.0);
  // Odd padding 213: top = round(106.5 - 0.1) = 106, bottom = round(106.6) = 107.
  Letterboxed b = letterbox(solid(427, 640), 640, 640);
  EXPECT_EQ(b.top, 106);
  EXPECT_EQ(b.bottom, 107);
  EXPECT_DOUBLE_EQ(b.dh, 106.5);
  // 1280x720: r = 0.5 -> 640x360, 140 each side.
  Letterboxed c = letterbox(solid(720, 1280), 640, 640);
  EXPECT_EQ(c.top, 140);
  EXPECT_EQ(c.bottom, 140);
  EXPECT_DOUBLE_EQ(c.ratio_w, 0.5);
  // Python round ties to even: 721 * 0.5 = 360.5 -> 360; 723 * 0.5 = 361.5 -> 362.
  EXPECT_EQ(letterbox(solid(721, 1280), 640, 640).top, 140);
  Letterboxed d = letterbox(solid(723, 1280), 640, 640);
  EXPECT_EQ(d.top + d.bottom, 640 - 362);
  // Padding is (114, 114, 114); the image keeps its pixels.
  EXPECT_EQ(a.image.at<cv::Vec3b>(0, 0), cv::Vec3b(114, 114, 114));
  EXPECT_EQ(a.image.at<cv::Vec3b>(639, 639), cv::Vec3b(114, 114, 114));
  EXPECT_EQ(a.image.at<cv::Vec3b>(320, 320), cv::Vec3b(10, 20, 30));
}

TEST(Letterbox, auto_rect_scaleup_and_stretch) {
  // Minimal rectangle: 1280x720 -> 640x384 (spec 6.4).
  Letterboxed r = letterbox(solid(720, 1280), 640, 640, {.auto_rect = true});
  EXPECT_EQ(r.image.rows, 384);
  EXPECT_EQ(r.image.cols, 640);
  EXPECT_EQ(r.top, 12);
  // scaleup off: a small image is only padded.
  Letterboxed s = letterbox(solid(100, 200), 640, 640, {.scaleup = false});
  EXPECT_DOUBLE_EQ(s.ratio_w, 1.0);
  EXPECT_EQ(s.left, 220);
  EXPECT_EQ(s.top, 270);
  // scale_fill: stretched, separate ratios, no padding.
  Letterboxed f = letterbox(solid(100, 200), 320, 320, {.scale_fill = true});
  EXPECT_EQ(f.image.rows, 320);
  EXPECT_EQ(f.top + f.bottom + f.left + f.right, 0);
  EXPECT_DOUBLE_EQ(f.ratio_w, 1.6);
  EXPECT_DOUBLE_EQ(f.ratio_h, 3.2);
  EXPECT_THROW(letterbox(cv::Mat(), 640, 640), std::invalid_argument);
}

TEST(ImageTensor, bgr_to_rgb_over_255) {
  cv::Mat img = solid(2, 3);
  img.at<cv::Vec3b>(1, 2) = cv::Vec3b(255, 0, 51);  // B G R
  const Tensor t = image_to_tensor(img);
  ASSERT_EQ(t.shape(), (Shape{1, 3, 2, 3}));
  EXPECT_EQ(t.dtype(), DType::f32);
  EXPECT_FLOAT_EQ(static_cast<float>(t.at({0, 0, 0, 0})), 30.0f / 255.0f);  // R first
  EXPECT_FLOAT_EQ(static_cast<float>(t.at({0, 2, 0, 0})), 10.0f / 255.0f);
  EXPECT_FLOAT_EQ(static_cast<float>(t.at({0, 0, 1, 2})), 0.2f);
  EXPECT_FLOAT_EQ(static_cast<float>(t.at({0, 2, 1, 2})), 1.0f);
}

TEST(ReadImage, clear_errors_for_missing_empty_and_corrupt_files) {
  const fs::path dir = scratch_dir("read_image_errors");
  std::ofstream(dir / "empty.jpg").close();
  std::ofstream(dir / "junk.jpg") << "this is not a jpeg at all";
  for (const char* name : {"missing.jpg", "empty.jpg", "junk.jpg"}) {
    const std::string p = (dir / name).string();
    try {
      read_image(p);
      ADD_FAILURE() << "no exception for " << p;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("cannot read image '" + p + "'"), std::string::npos) << e.what();
    }
  }
}

TEST(Predict, folder_with_a_corrupt_image_writes_all_outputs_for_the_rest) {
  const fs::path src = scratch_dir("predict_src");
  cv::Mat a(240, 320, CV_8UC3, cv::Scalar(40, 90, 160)), b(200, 150, CV_8UC3, cv::Scalar(200, 200, 200));
  cv::circle(a, {160, 120}, 60, cv::Scalar(0, 0, 255), cv::FILLED);
  cv::rectangle(b, {20, 30}, {120, 170}, cv::Scalar(255, 0, 0), cv::FILLED);
  ASSERT_TRUE(cv::imwrite((src / "a.jpg").string(), a));
  ASSERT_TRUE(cv::imwrite((src / "b.png").string(), b));
  std::ofstream(src / "c_corrupt.jpg") << "\xff\xd8\xff garbage, not a decodable jpeg";
  std::ofstream(src / "notes.txt") << "not an image";

  const std::vector<fs::path> files = list_sources(src.string());
  ASSERT_EQ(files.size(), 3u);  // notes.txt is not an image

  exporting::EagerDetector model(std::make_shared<nn::YoloV8>(nn::YoloV8Options{'n', 3, 5, true}));
  PredictOptions opt;
  opt.imgsz = 320;
  opt.nms.conf = 1e-7f;  // an untrained head scores ~1e-5: keep some boxes
  opt.nms.max_det = 20;
  const fs::path base = scratch_dir("predict_runs") / "exp";
  opt.out = util::increment_run_dir(base, false);
  EXPECT_EQ(opt.out, base);
  opt.save_raw = (opt.out / "raw.npy").string();
  opt.names = {"red", "blue"};  // class 2 falls back to class2
  const PredictSummary s = exporting::predict_files(model, files, opt, nullptr);
  EXPECT_EQ(s.done, 2);
  ASSERT_EQ(s.skipped.size(), 1u);
  EXPECT_NE(s.skipped[0].find("c_corrupt.jpg"), std::string::npos);

  for (const auto& [name, h, w] : {std::tuple<std::string, int, int>{"a.jpg", 240, 320}, {"b.png", 200, 150}}) {
    // 1. the annotated image, original size
    const cv::Mat out = cv::imread((opt.out / name).string());
    ASSERT_FALSE(out.empty()) << name;
    EXPECT_EQ(out.rows, h);
    EXPECT_EQ(out.cols, w);
    // 2. the label file: rows "cls cx cy w h conf", normalised
    const std::string stem = fs::path(name).stem().string();
    std::ifstream txt(opt.out / "labels" / (stem + ".txt"));
    ASSERT_TRUE(txt.good()) << stem;
    std::string line;
    int rows = 0;
    while (std::getline(txt, line)) {
      std::istringstream is(line);
      int cls;
      double v[5];
      ASSERT_TRUE(is >> cls >> v[0] >> v[1] >> v[2] >> v[3] >> v[4]) << line;
      EXPECT_TRUE(cls >= 0 && cls < 3) << line;
      for (double e : v) EXPECT_TRUE(e >= 0 && e <= 1) << line;
      ++rows;
    }
    EXPECT_GT(rows, 0) << stem;
    EXPECT_LE(rows, 20) << stem;
    // 3. the raw head output [1, 4 + nc, N] at 320x320: N = 40^2 + 20^2 + 10^2
    const Tensor raw = load_npy((opt.out / ("raw_" + stem + ".npy")).string());
    EXPECT_EQ(raw.shape(), (Shape{1, 7, 2100}));
    EXPECT_EQ(raw.dtype(), DType::f32);
  }
  EXPECT_FALSE(fs::exists(opt.out / "c_corrupt.jpg"));
  // A second run goes to exp2.
  EXPECT_EQ(util::increment_run_dir(base, false).filename(), "exp2");
  EXPECT_EQ(util::increment_run_dir(base, true), base);
}

TEST(Predict, names_from_yaml_list_map_or_data_yaml) {
  const fs::path dir = scratch_dir("names_yaml");
  std::ofstream(dir / "list.yaml") << "- cat\n- dog\n";
  std::ofstream(dir / "map.yaml") << "0: person\n2: car\n";
  std::ofstream(dir / "data.yaml") << "path: ../x\ntrain: images/train\nnames:\n  0: mug\n  1: pen\n";
  std::ofstream(dir / "bad.yaml") << "just a string\n";
  EXPECT_EQ(read_names_yaml((dir / "list.yaml").string()), (std::vector<std::string>{"cat", "dog"}));
  // A gap in the ids is an error, as in ultralytics check_class_names (data/names.h).
  try {
    read_names_yaml((dir / "map.yaml").string());
    ADD_FAILURE() << "accepted ids 0, 2";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find((dir / "map.yaml").string() + ":1: 'names': ids must be 0..N-1, 1 is missing"),
              std::string::npos) << e.what();
  }
  EXPECT_EQ(read_names_yaml((dir / "data.yaml").string()), (std::vector<std::string>{"mug", "pen"}));
  EXPECT_THROW(read_names_yaml((dir / "bad.yaml").string()), std::runtime_error);
}

}  // namespace
}  // namespace auxft::data
