// Evaluation preprocessing (see image_input.h).
#include "personalize/image_input.h"

#include <algorithm>

#include "data/image.h"

namespace auxft::personalize {

PreparedImage prepare_image(const cv::Mat& bgr, int imgsz) {
  PreparedImage p;
  p.original = bgr;
  cv::Mat canvas = data::letterbox_square(data::resize_long_side(bgr, imgsz, false), imgsz, p.lb);
  p.lb.orig_w = bgr.cols;
  p.lb.orig_h = bgr.rows;
  p.x = Tensor::empty({1, 3, imgsz, imgsz});
  data::bgr_to_rgb_chw(canvas, p.x.data<float>());
  return p;
}

PreparedImage prepare_image(const std::string& path, int imgsz) { return prepare_image(data::read_image(path), imgsz); }

PixelBox label_to_canvas(const data::Box& b, const data::Letterbox& lb) {
  const data::Box c = data::boxes_to_canvas({b}, lb).at(0);
  const float S = static_cast<float>(lb.size);
  return {(c.cx - c.w / 2) * S, (c.cy - c.h / 2) * S, (c.cx + c.w / 2) * S, (c.cy + c.h / 2) * S};
}

PixelBox canvas_to_original(const PixelBox& b, const data::Letterbox& lb) {
  const double gain = static_cast<double>(lb.resized_h) / static_cast<double>(lb.orig_h);
  auto fx = [&](float v) {
    return static_cast<float>(std::clamp((v - lb.left) / gain, 0.0, static_cast<double>(lb.orig_w)));
  };
  auto fy = [&](float v) {
    return static_cast<float>(std::clamp((v - lb.top) / gain, 0.0, static_cast<double>(lb.orig_h)));
  };
  return {fx(b.x0), fy(b.y0), fx(b.x1), fy(b.y1)};
}

PixelBox original_to_canvas(const PixelBox& b, const data::Letterbox& lb) {
  const double gain = static_cast<double>(lb.resized_h) / static_cast<double>(lb.orig_h);
  auto fx = [&](float v) { return static_cast<float>(v * gain + lb.left); };
  auto fy = [&](float v) { return static_cast<float>(v * gain + lb.top); };
  return {fx(b.x0), fy(b.y0), fx(b.x1), fy(b.y1)};
}

}  // namespace auxft::personalize
