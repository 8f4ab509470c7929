// Annotating an image with detections: boxes, "name 0.87" labels, a stable
// colour per class, line width as ultralytics' Annotator.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "nn/yolo/postprocess.h"

namespace auxft::exporting {

// Draws each detection (box in the image's pixel frame) with "name 0.87".
// names[cls] if present, else "class<cls>".
void draw_detections(cv::Mat& bgr, const std::vector<nn::Detection>& dets, const std::vector<std::string>& names);

// A stable colour per class (BGR).
cv::Scalar class_color(int cls);

}  // namespace auxft::exporting
