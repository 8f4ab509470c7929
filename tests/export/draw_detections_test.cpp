// Detection labels never overprint each other and never leave the image
// (export/draw_detections.h).
#include "export/draw_detections.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

namespace auxft::exporting {
namespace {

bool inside(const cv::Rect& r, cv::Size s) { return r.x >= 0 && r.y >= 0 && r.x + r.width <= s.width && r.y + r.height <= s.height; }

TEST(DrawLabels, PlacedAboveTheBoxWhenThereIsRoom) {
  EXPECT_EQ(place_label({20, 50}, {30, 12}, {200, 100}, {}), cv::Rect(20, 38, 30, 12));
}

TEST(DrawLabels, InsideTheBoxAtTheTopEdge) {
  EXPECT_EQ(place_label({20, 5}, {30, 12}, {200, 100}, {}), cv::Rect(20, 5, 30, 12));
}

TEST(DrawLabels, ShiftedLeftToEndInsideTheRightEdge) {
  // A box whose corner is 10 px from the right edge: the 60 px label ends at the edge.
  EXPECT_EQ(place_label({190, 50}, {60, 12}, {200, 100}, {}), cv::Rect(140, 38, 60, 12));
  // Wider than the image: clipped to it, starting at 0.
  EXPECT_EQ(place_label({50, 50}, {300, 12}, {200, 100}, {}), cv::Rect(0, 38, 200, 12));
}

TEST(DrawLabels, CollidingLabelsStackDownThenUp) {
  std::vector<cv::Rect> placed;
  for (int i = 0; i < 5; ++i) placed.push_back(place_label({20, 50}, {30, 12}, {200, 100}, placed).value());
  EXPECT_EQ(placed[0], cv::Rect(20, 38, 30, 12));
  EXPECT_EQ(placed[1], cv::Rect(20, 50, 30, 12));
  EXPECT_EQ(placed[2], cv::Rect(20, 62, 30, 12));
  EXPECT_EQ(placed[3], cv::Rect(20, 74, 30, 12));
  EXPECT_EQ(placed[4], cv::Rect(20, 86, 30, 12));  // ends at 98 <= 100
  // Full below (86 + 12 + 12 > 100): the next goes up.
  placed.push_back(place_label({20, 50}, {30, 12}, {200, 100}, placed).value());
  EXPECT_EQ(placed[5], cv::Rect(20, 26, 30, 12));
  placed.push_back(place_label({20, 50}, {30, 12}, {200, 100}, placed).value());
  placed.push_back(place_label({20, 50}, {30, 12}, {200, 100}, placed).value());
  EXPECT_EQ(placed[7], cv::Rect(20, 2, 30, 12));
  // The column is full (2 px left above): left out rather than overprinted.
  EXPECT_FALSE(place_label({20, 50}, {30, 12}, {200, 100}, placed).has_value());
  EXPECT_EQ(place_label({120, 50}, {30, 12}, {200, 100}, placed), cv::Rect(120, 38, 30, 12));  // another column is free
  for (size_t i = 0; i < placed.size(); ++i)
    for (size_t j = i + 1; j < placed.size(); ++j) EXPECT_EQ((placed[i] & placed[j]).area(), 0) << i << " " << j;
}

// On a picture: two boxes with one corner at the right edge get two label
// rows in their class colours, both inside the image.
TEST(DrawLabels, TwoBoxesAtTheRightEdgeGetTwoVisibleLabels) {
  cv::Mat img(120, 160, CV_8UC3, cv::Scalar(0, 0, 0));
  nn::Detection a{150, 60, 159, 100, 0.9f, 0}, b{150, 60, 159, 110, 0.8f, 1};
  draw_detections(img, {a, b}, {"person", "bicycle"}, 2);
  const int lw = 2, tf = 1;
  int base = 0;
  const cv::Size ts = cv::getTextSize("person 0.90", cv::FONT_HERSHEY_SIMPLEX, lw / 3.0, tf, &base);
  const cv::Rect first = place_label({150, 60}, {ts.width + 2, ts.height + base + tf + 1}, img.size(), {}).value();
  ASSERT_TRUE(inside(first, img.size()));
  EXPECT_LT(first.x, 150);  // moved left: at x = 150 it would be cut
  // The label's left column shows its class colour (the filled box), not black.
  const cv::Scalar c0 = class_color(0), c1 = class_color(1);
  const cv::Vec3b p0 = img.at<cv::Vec3b>(first.y + 1, first.x);
  EXPECT_EQ(p0, cv::Vec3b(c0[0], c0[1], c0[2]));
  // The second label sits below the first (stacked), in its own colour.
  const cv::Vec3b p1 = img.at<cv::Vec3b>(first.y + first.height + 1, first.x + 1);
  EXPECT_EQ(p1, cv::Vec3b(c1[0], c1[1], c1[2]));
}

TEST(DrawLabels, LineWidthIsUltralyticsDefault) {
  EXPECT_EQ(default_line_width(cv::Mat(480, 640, CV_8UC3)), 2);     // round(1.68) = 2
  EXPECT_EQ(default_line_width(cv::Mat(1000, 1000, CV_8UC3)), 3);
  EXPECT_EQ(default_line_width(cv::Mat(1080, 1920, CV_8UC3)), 4);   // Python's round(4.5) = 4 (half to even)
}

}  // namespace
}  // namespace auxft::exporting
