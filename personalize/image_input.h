// The AuXFT evaluation preprocessing of one image (auxft.md §6.2): read
// (BGR), resize the long side to imgsz (INTER_AREA shrinking, INTER_LINEAR
// enlarging), letterbox to imgsz x imgsz with 114 padding, RGB /255 CHW.
// Plus the mappings between the canvas and the original image that
// clean_predictions (§6.6) uses.
#pragma once

#include <opencv2/core.hpp>

#include <string>

#include "core/tensor.h"
#include "data/labels.h"
#include "data/transforms.h"
#include "personalize/ddfp.h"

namespace auxft::personalize {

struct PreparedImage {
  cv::Mat original;       // BGR as read
  Tensor x;               // [1, 3, imgsz, imgsz] float32
  data::Letterbox lb;
};

PreparedImage prepare_image(const std::string& path, int imgsz);
PreparedImage prepare_image(const cv::Mat& bgr, int imgsz);

// A label box (normalised cx, cy, w, h of the original image) on the canvas,
// in pixels, as the reference's xyxy(bboxes) * imgsz.
PixelBox label_to_canvas(const data::Box& b, const data::Letterbox& lb);

// clean_predictions' un-letterbox: subtract (left, top), divide by the gain
// resized_h / orig_h, clip x to [0, w0] and y to [0, h0].
PixelBox canvas_to_original(const PixelBox& b, const data::Letterbox& lb);

// Canvas <- original pixels (for a user's box on the original image).
PixelBox original_to_canvas(const PixelBox& b, const data::Letterbox& lb);

}  // namespace auxft::personalize
