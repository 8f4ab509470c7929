// Class and instance names are data (issue 15): detect's stdout summary and
// every drawn label write a control byte as \xNN (util::printable), never raw.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include <string>
#include <vector>

#include "export/draw_detections.h"
#include "export/predict.h"

namespace auxft::exporting {
namespace {

TEST(PrintableNames, DetectSummaryLineEscapesControlBytes) {
  const std::vector<nn::Detection> dets = {{0, 0, 10, 10, 0.9f, 0}, {5, 5, 20, 20, 0.8f, 1}, {1, 1, 4, 4, 0.7f, 1}};
  EXPECT_EQ(summary_line(dets, {"cup\x1b[31m", "two\nlines"}), "1 cup\\x1b[31m, 2 two\\x0aliness");
  EXPECT_EQ(summary_line(dets, {"cup"}), "1 cup, 2 class1s");
  EXPECT_EQ(summary_line({}, {"cup"}), "(no detections)");
}

cv::Mat drawn(const std::string& label) {
  cv::Mat img(120, 200, CV_8UC3, cv::Scalar(40, 40, 40));
  draw_labeled_boxes(img, {{{20, 40, 180, 110, 0.9f, 0}, label}}, 2);
  return img;
}

bool same(const cv::Mat& a, const cv::Mat& b) { return cv::norm(a, b, cv::NORM_INF) == 0; }

// cv::putText draws a control byte as '?': drawn raw, "cup\x1b[31m" would look
// exactly like "cup?[31m". Escaped, it is the longer text "cup\x1b[31m".
TEST(PrintableNames, DrawnLabelsEscapeControlBytes) {
  EXPECT_TRUE(same(drawn("cup\x1b[31m 0.90"), drawn("cup\x1b[31m 0.90")));  // deterministic
  EXPECT_FALSE(same(drawn("cup\x1b[31m 0.90"), drawn("cup?[31m 0.90")));
  EXPECT_FALSE(same(drawn("two\nlines 0.90"), drawn("two?lines 0.90")));
  EXPECT_TRUE(same(drawn("plain 0.90"), drawn("plain 0.90")));
}

}  // namespace
}  // namespace auxft::exporting
