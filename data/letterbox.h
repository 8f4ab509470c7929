// LetterBox exactly as ultralytics (spec section 6.2): resize keeping the
// aspect ratio, pad with (114, 114, 114) to the target shape (or, with
// auto_rect, only up to the next multiple of the stride).
#pragma once

#include <opencv2/core.hpp>

namespace auxft::data {

struct LetterboxOptions {
  bool auto_rect = false;   // minimal stride-multiple rectangle (ultralytics predict with .pt weights)
  bool scale_fill = false;  // stretch to the target, no padding
  bool scaleup = true;      // allow r > 1
  bool center = true;       // split the padding between both sides
  int stride = 32;
  int pad_value = 114;
};

struct Letterboxed {
  cv::Mat image;               // the padded image (same type as the input)
  double ratio_w = 1, ratio_h = 1;  // resize ratios (equal unless scale_fill)
  double dw = 0, dh = 0;       // padding per side before rounding (boxes shift by these)
  int top = 0, bottom = 0, left = 0, right = 0;  // rounded borders actually added
};

// new_h x new_w target. Steps: r = min(new_h/h, new_w/w) (<= 1 without
// scaleup); resized size (round(w r), round(h r)) with Python round (ties to
// even), INTER_LINEAR only if the size changes; padding dw, dh (mod stride
// with auto_rect), halved when centred; top = round(dh - 0.1),
// bottom = round(dh + 0.1), likewise left/right. Throws std::invalid_argument
// for an empty image or target, or when a resized side rounds to 0 pixels.
Letterboxed letterbox(const cv::Mat& img, int new_h, int new_w, const LetterboxOptions& opt = {});

}  // namespace auxft::data
