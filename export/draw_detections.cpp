// Box drawing as ultralytics' Annotator, labels laid out (see export/draw_detections.h).
#include "export/draw_detections.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

#include "util/printable.h"

namespace auxft::exporting {
namespace {

bool overlaps_any(const cv::Rect& r, const std::vector<cv::Rect>& placed) {
  for (const cv::Rect& p : placed)
    if ((r & p).area() > 0) return true;
  return false;
}

}  // namespace

cv::Scalar class_color(int cls) {
  // Hues spread by the golden angle, saturated and bright.
  const double hue = std::fmod(cls * 137.508, 360.0) / 2.0;  // OpenCV hue is 0..180
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(hue, 200, 230)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  const cv::Vec3b v = bgr.at<cv::Vec3b>(0, 0);
  return {double(v[0]), double(v[1]), double(v[2])};
}

int default_line_width(const cv::Mat& img) {
  // Python's round: half to even (std::nearbyint in the default rounding mode), 1920x1080 -> 4.
  return std::max(static_cast<int>(std::nearbyint((img.rows + img.cols) / 2.0 * 0.003)), 2);
}

std::optional<cv::Rect> place_label(cv::Point corner, cv::Size label, cv::Size image,
                                    const std::vector<cv::Rect>& placed) {
  const int w = std::min(label.width, image.width), h = std::min(label.height, image.height);
  const int x = std::clamp(corner.x, 0, image.width - w);
  const int above = corner.y - h, max_y = image.height - h;
  const int y0 = std::clamp(above >= 0 ? above : corner.y, 0, max_y);  // inside the box when above would leave the top
  // Down by whole label heights first (a column of labels under the first), then up.
  for (int y = y0; y <= max_y; y += h)
    if (!overlaps_any({x, y, w, h}, placed)) return cv::Rect(x, y, w, h);
  for (int y = y0 - h; y >= 0; y -= h)
    if (!overlaps_any({x, y, w, h}, placed)) return cv::Rect(x, y, w, h);
  return std::nullopt;  // no free row: overprinted text would be unreadable, leave it out
}

std::string detection_label(const nn::Detection& d, const std::vector<std::string>& names) {
  const std::string name =
      d.cls >= 0 && d.cls < static_cast<int>(names.size()) ? names[d.cls] : "class" + std::to_string(d.cls);
  char conf[32];
  std::snprintf(conf, sizeof conf, " %.2f", double(d.conf));
  return name + conf;
}

void draw_labeled_boxes(cv::Mat& img, const std::vector<LabeledBox>& boxes, int line_width) {
  const int lw = line_width > 0 ? line_width : default_line_width(img);
  const int tf = std::max(lw - 1, 1);
  const double fs = lw / 3.0;
  for (const LabeledBox& b : boxes) {
    const nn::Detection& d = b.det;
    cv::rectangle(img, cv::Point(static_cast<int>(d.x1), static_cast<int>(d.y1)),
                  cv::Point(static_cast<int>(d.x2), static_cast<int>(d.y2)), class_color(d.cls), lw, cv::LINE_AA);
  }
  std::vector<cv::Rect> placed;
  for (const LabeledBox& b : boxes) {
    // Class and instance names are data: a control byte is drawn as \xNN (issue 15).
    const std::string text = util::printable(b.label);
    int base = 0;
    const cv::Size ts = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, fs, tf, &base);
    // The filled box holds the glyphs' full height (ascent + baseline + the
    // stroke), so a label stacked right under it is not overprinted.
    const std::optional<cv::Rect> at = place_label({static_cast<int>(b.det.x1), static_cast<int>(b.det.y1)},
                                                   {ts.width + 2, ts.height + base + tf + 1}, img.size(), placed);
    if (!at) continue;
    const cv::Rect r = *at;
    placed.push_back(r);
    cv::rectangle(img, r, class_color(b.det.cls), cv::FILLED, cv::LINE_AA);
    cv::putText(img, text, {r.x + 1, r.y + ts.height + 1}, cv::FONT_HERSHEY_SIMPLEX, fs, cv::Scalar(255, 255, 255),
                tf, cv::LINE_AA);
  }
}

void draw_detections(cv::Mat& img, const std::vector<nn::Detection>& dets, const std::vector<std::string>& names,
                     int line_width) {
  std::vector<LabeledBox> boxes;
  for (const nn::Detection& d : dets) boxes.push_back({d, detection_label(d, names)});
  draw_labeled_boxes(img, boxes, line_width);
}

}  // namespace auxft::exporting
