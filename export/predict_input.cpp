// The network input and the way back (see predict_input.h).
#include "export/predict_input.h"

#include <algorithm>
#include <stdexcept>

#include "data/image.h"
#include "data/letterbox.h"

namespace auxft::exporting {
namespace {

double canvas_gain(const data::Letterbox& lb) {
  return static_cast<double>(lb.resized_h) / static_cast<double>(lb.orig_h);
}

NetworkInput ultralytics_input(const cv::Mat& bgr, const InputOptions& opt) {
  data::LetterboxOptions lo;
  lo.auto_rect = opt.rect;
  NetworkInput in;
  in.x = data::image_to_tensor(data::letterbox(bgr, opt.imgsz, opt.imgsz, lo).image);
  return in;
}

NetworkInput auxft_eval_input(const cv::Mat& bgr, const InputOptions& opt) {
  if (bgr.empty()) throw std::invalid_argument("letterbox: empty image");
  NetworkInput in;
  data::Letterbox& lb = in.geometry.lb;
  const cv::Mat canvas = data::letterbox_square(data::resize_long_side(bgr, opt.imgsz, false), opt.imgsz, lb);
  lb.orig_w = bgr.cols;
  lb.orig_h = bgr.rows;
  in.x = Tensor::empty({1, 3, opt.imgsz, opt.imgsz});
  data::bgr_to_rgb_chw(canvas, in.x.data<float>());
  return in;
}

}  // namespace

NetworkInput prepare_input(const cv::Mat& bgr, const InputOptions& opt) {
  NetworkInput in = opt.style == InputStyle::ultralytics ? ultralytics_input(bgr, opt) : auxft_eval_input(bgr, opt);
  InputGeometry& g = in.geometry;
  g.style = opt.style;
  g.image_h = bgr.rows;
  g.image_w = bgr.cols;
  g.input_h = in.x.size(2);
  g.input_w = in.x.size(3);
  return in;
}

void scale_to_image(std::vector<nn::Detection>& dets, const InputGeometry& g) {
  if (g.style == InputStyle::ultralytics) {
    nn::scale_boxes(dets, g.input_h, g.input_w, g.image_h, g.image_w);
    return;
  }
  for (nn::Detection& d : dets) canvas_to_image(d.x1, d.y1, d.x2, d.y2, g.lb);
}

void canvas_to_image(float& x0, float& y0, float& x1, float& y1, const data::Letterbox& lb) {
  const double gain = canvas_gain(lb);
  // (v - left) is float arithmetic, the division double (kept bit for bit from personalize).
  auto fx = [&](float v) {
    return static_cast<float>(std::clamp((v - lb.left) / gain, 0.0, static_cast<double>(lb.orig_w)));
  };
  auto fy = [&](float v) {
    return static_cast<float>(std::clamp((v - lb.top) / gain, 0.0, static_cast<double>(lb.orig_h)));
  };
  x0 = fx(x0), y0 = fy(y0), x1 = fx(x1), y1 = fy(y1);
}

void image_to_canvas(float& x0, float& y0, float& x1, float& y1, const data::Letterbox& lb) {
  const double gain = canvas_gain(lb);
  auto fx = [&](float v) { return static_cast<float>(v * gain + lb.left); };
  auto fy = [&](float v) { return static_cast<float>(v * gain + lb.top); };
  x0 = fx(x0), y0 = fy(y0), x1 = fx(x1), y1 = fy(y1);
}

}  // namespace auxft::exporting
