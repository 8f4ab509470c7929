// Annotating an image with detections: boxes, "name 0.87" labels, a stable
// colour per class, line width as ultralytics' Annotator.
//
// Labels never overprint each other and never leave the image: every box is
// drawn first, then every label, each in a filled box placed above the
// detection's top-left corner (inside the box when that would leave the top),
// shifted left to end inside the right edge, and moved down (or up) by whole
// label heights past any label already placed that it would overlap. A
// label that finds no free place in its column is left out (its box is drawn).
#pragma once

#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

#include "nn/yolo/postprocess.h"

namespace auxft::exporting {

// A detection (box in the image's pixel frame, cls picks the colour) and the text of its label.
struct LabeledBox {
  nn::Detection det;
  std::string label;
};

// line_width 0: ultralytics' max(round((H + W) / 2 * 0.003), 2).
int default_line_width(const cv::Mat& img);

// Draws the boxes, then the labels (see above), with line_width (0 = default).
void draw_labeled_boxes(cv::Mat& bgr, const std::vector<LabeledBox>& boxes, int line_width = 0);

// "name 0.87": names[cls] if present, else "class<cls>".
std::string detection_label(const nn::Detection& d, const std::vector<std::string>& names);

// Draws each detection with detection_label().
void draw_detections(cv::Mat& bgr, const std::vector<nn::Detection>& dets, const std::vector<std::string>& names,
                     int line_width = 0);

// Where a label of size `label` goes for a box with top-left `corner` in an
// image of `image` size, given the label boxes already placed (see above);
// nullopt when every row of its column is taken.
std::optional<cv::Rect> place_label(cv::Point corner, cv::Size label, cv::Size image,
                                    const std::vector<cv::Rect>& placed);

// A stable colour per class (BGR).
cv::Scalar class_color(int cls);

}  // namespace auxft::exporting
