// detect on a folder holding degenerate images: one so thin that a side
// letterboxes to 0 pixels (4000x1 at 640), and a 0-byte file, are reported by
// name and skipped exactly like a corrupt JPEG; the good image is detected.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include "data/letterbox.h"
#include "export/detector_eager.h"
#include "export/predict.h"
#include "tests/support/data_test_util.h"

namespace auxft::data {
namespace {

namespace fs = std::filesystem;
using testing::fresh_dir;
using exporting::list_sources;
using exporting::PredictOptions;
using exporting::PredictSummary;

cv::Mat solid(int h, int w) { return cv::Mat(h, w, CV_8UC3, cv::Scalar(10, 20, 30)); }

// The std::invalid_argument message of letterbox(img, 640, 640, opt), or "".
std::string letterbox_error(const cv::Mat& img, const LetterboxOptions& opt = {}) {
  try {
    letterbox(img, 640, 640, opt);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(LetterboxDegenerate, ASideThatRoundsToZeroIsAClearError) {
  // 4000x1 (w x h): r = 640 / 4000 = 0.16, the height rounds to 0.
  EXPECT_EQ(letterbox_error(solid(1, 4000)),
            "letterbox: a 4000x1 (w x h) image scales to 640x0 for a 640x640 input: a side rounds to 0 pixels");
  EXPECT_NE(letterbox_error(solid(4000, 1), {.auto_rect = true}).find("1x4000 (w x h) image scales to 0x640"),
            std::string::npos);
  EXPECT_NE(letterbox_error(solid(3, 4000)), "");  // 3 * 0.16 = 0.48 -> 0
  // 4 * 0.16 = 0.64 rounds to 1: still a valid (if thin) image.
  const Letterboxed ok = letterbox(solid(4, 4000), 640, 640);
  EXPECT_EQ(ok.image.rows, 640);
  EXPECT_EQ(ok.image.cols, 640);
  EXPECT_EQ(ok.top + ok.bottom, 639);
  // A 1x1 image scales up to the full input.
  const Letterboxed one = letterbox(solid(1, 1), 640, 640);
  EXPECT_EQ(one.image.rows, 640);
  EXPECT_EQ(one.top + one.bottom + one.left + one.right, 0);
}

TEST(PredictDegenerate, ThinAndEmptyImagesAreSkippedByNameTheRestDetected) {
  const fs::path src = fresh_dir("_src");
  testing::write_image(src / "a_good.jpg", 320, 240);
  ASSERT_TRUE(cv::imwrite((src / "b_thin.png").string(), solid(1, 4000)));
  testing::write_text(src / "c_empty.jpg", "");
  ASSERT_TRUE(cv::imwrite((src / "d_dot.png").string(), solid(1, 1)));
  const std::vector<fs::path> files = list_sources(src.string());
  ASSERT_EQ(files.size(), 4u);

  exporting::EagerDetector model(std::make_shared<nn::YoloV8>(nn::YoloV8Options{'n', 2, 0, true}));
  PredictOptions opt;
  opt.imgsz = 64;  // thin still rounds to 0: 1 * 64 / 4000
  opt.nms.conf = 1e-7f;
  opt.out = fresh_dir("_out");
  const PredictSummary s = exporting::predict_files(model, files, opt, nullptr);
  EXPECT_EQ(s.done, 2);  // a_good and the 1x1 d_dot
  ASSERT_EQ(s.skipped.size(), 2u);
  EXPECT_EQ(s.skipped[0].rfind((src / "b_thin.png").string() + ": cannot use image '", 0), 0u) << s.skipped[0];
  EXPECT_NE(s.skipped[0].find("4000x1 (w x h) image scales to 64x0"), std::string::npos) << s.skipped[0];
  EXPECT_NE(s.skipped[1].find("c_empty.jpg': empty file"), std::string::npos) << s.skipped[1];
  EXPECT_TRUE(fs::exists(opt.out / "labels" / "a_good.txt"));
  EXPECT_TRUE(fs::exists(opt.out / "labels" / "d_dot.txt"));
  EXPECT_FALSE(fs::exists(opt.out / "labels" / "b_thin.txt"));
  EXPECT_FALSE(fs::exists(opt.out / "b_thin.png"));
}

}  // namespace
}  // namespace auxft::data
