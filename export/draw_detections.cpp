// Box drawing as ultralytics' Annotator (see export/draw_detections.h).
#include "export/draw_detections.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgproc.hpp>

namespace auxft::exporting {

cv::Scalar class_color(int cls) {
  // Hues spread by the golden angle, saturated and bright.
  const double hue = std::fmod(cls * 137.508, 360.0) / 2.0;  // OpenCV hue is 0..180
  cv::Mat hsv(1, 1, CV_8UC3, cv::Scalar(hue, 200, 230)), bgr;
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
  const cv::Vec3b v = bgr.at<cv::Vec3b>(0, 0);
  return {double(v[0]), double(v[1]), double(v[2])};
}

void draw_detections(cv::Mat& img, const std::vector<nn::Detection>& dets, const std::vector<std::string>& names) {
  // Line width as ultralytics' Annotator: max(round((H + W) / 2 * 0.003), 2).
  const int lw = std::max(static_cast<int>(std::lround((img.rows + img.cols) / 2.0 * 0.003)), 2);
  const int tf = std::max(lw - 1, 1);
  const double fs = lw / 3.0;
  for (const nn::Detection& d : dets) {
    const cv::Scalar col = class_color(d.cls);
    const cv::Point p1(static_cast<int>(d.x1), static_cast<int>(d.y1)), p2(static_cast<int>(d.x2), static_cast<int>(d.y2));
    cv::rectangle(img, p1, p2, col, lw, cv::LINE_AA);
    const std::string name = d.cls >= 0 && d.cls < static_cast<int>(names.size()) ? names[d.cls]
                                                                                  : "class" + std::to_string(d.cls);
    char label[256];
    std::snprintf(label, sizeof label, "%s %.2f", name.c_str(), double(d.conf));
    int base = 0;
    const cv::Size ts = cv::getTextSize(label, cv::FONT_HERSHEY_SIMPLEX, fs, tf, &base);
    const bool above = p1.y - ts.height - 3 >= 0;  // label inside the box when it would leave the image
    const cv::Point t1 = p1, t2(p1.x + ts.width, above ? p1.y - ts.height - 3 : p1.y + ts.height + 3);
    cv::rectangle(img, t1, t2, col, cv::FILLED, cv::LINE_AA);
    const cv::Point org(p1.x, above ? p1.y - 2 : p1.y + ts.height + 2);
    cv::putText(img, label, org, cv::FONT_HERSHEY_SIMPLEX, fs, cv::Scalar(255, 255, 255), tf, cv::LINE_AA);
  }
}

}  // namespace auxft::exporting
