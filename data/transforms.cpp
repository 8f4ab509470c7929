#include "data/transforms.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "data/letterbox.h"

namespace auxft::data {

cv::Mat resize_long_side(const cv::Mat& bgr, int imgsz, bool augment) {
  const int h0 = bgr.rows, w0 = bgr.cols;
  const double r = static_cast<double>(imgsz) / std::max(h0, w0);
  if (r == 1.0) return bgr;
  // ultralytics load_image: a ceiling, capped at imgsz (unlike LetterBox's round).
  const int w = std::min(static_cast<int>(std::ceil(w0 * r)), imgsz);
  const int h = std::min(static_cast<int>(std::ceil(h0 * r)), imgsz);
  const int interp = (augment || r > 1.0) ? cv::INTER_LINEAR : cv::INTER_AREA;
  cv::Mat out;
  cv::resize(bgr, out, cv::Size(std::max(w, 1), std::max(h, 1)), 0, 0, interp);
  return out;
}

cv::Mat letterbox_square(const cv::Mat& resized, int imgsz, Letterbox& lb) {
  if (resized.cols > imgsz || resized.rows > imgsz)
    throw std::invalid_argument("letterbox_square: image larger than the canvas");
  // nn's ultralytics LetterBox with scaleup off: the long side already equals
  // imgsz, so this only pads (centred, 114).
  LetterboxOptions opt;
  opt.scaleup = false;
  const Letterboxed out = letterbox(resized, imgsz, imgsz, opt);
  lb.resized_w = resized.cols;
  lb.resized_h = resized.rows;
  lb.size = imgsz;
  lb.pad_x = out.dw, lb.pad_y = out.dh;
  lb.left = out.left, lb.top = out.top;
  return out.image;
}

std::vector<Box> boxes_to_canvas(const std::vector<Box>& boxes, const Letterbox& lb) {
  std::vector<Box> out;
  out.reserve(boxes.size());
  const double s = lb.size;
  for (Box b : boxes) {
    b.cx = static_cast<float>((b.cx * lb.resized_w + lb.pad_x) / s);
    b.cy = static_cast<float>((b.cy * lb.resized_h + lb.pad_y) / s);
    b.w = static_cast<float>(b.w * lb.resized_w / s);
    b.h = static_cast<float>(b.h * lb.resized_h / s);
    out.push_back(b);
  }
  return out;
}

void hsv_jitter(cv::Mat& bgr, double hgain, double sgain, double vgain, Generator& g) {
  if (!hgain && !sgain && !vgain) return;
  const double r[3] = {g.uniform(-1, 1) * hgain + 1, g.uniform(-1, 1) * sgain + 1, g.uniform(-1, 1) * vgain + 1};
  cv::Mat lut(1, 256, CV_8UC3);
  for (int x = 0; x < 256; ++x) {
    // numpy: (x * r) % 180 then astype(uint8) truncates; clip for S and V.
    const double hh = std::fmod(x * r[0], 180.0);
    lut.at<cv::Vec3b>(0, x) = cv::Vec3b(static_cast<uint8_t>(hh < 0 ? hh + 180 : hh),
                                        static_cast<uint8_t>(std::clamp(x * r[1], 0.0, 255.0)),
                                        static_cast<uint8_t>(std::clamp(x * r[2], 0.0, 255.0)));
  }
  cv::Mat hsv;
  cv::cvtColor(bgr, hsv, cv::COLOR_BGR2HSV);
  cv::LUT(hsv, lut, hsv);
  cv::cvtColor(hsv, bgr, cv::COLOR_HSV2BGR);
}

void hflip_image(cv::Mat& bgr) { cv::flip(bgr, bgr, 1); }

void hflip_boxes(std::vector<Box>& boxes) {
  for (Box& b : boxes) b.cx = 1.0f - b.cx;
}

Tensor hflip_target(const Tensor& t) {
  if (!t.defined() || (t.dim() != 3 && t.dim() != 4))
    shape_error("hflip_target", "expected [C, h, w] or [B, C, h, w]; got " +
                                    (t.defined() ? shape_str(t.shape()) : std::string("undefined")));
  const Tensor src = t.is_contiguous() ? t : t.contiguous_copy();
  Tensor out = Tensor::empty(src.shape(), src.dtype());
  const int64_t w = src.size(-1), rows = src.numel() / std::max<int64_t>(w, 1);
  dispatch_float("hflip_target", src.dtype(), [&](auto tag) {
    using T = decltype(tag);
    const T* s = src.data<T>();
    T* d = out.data<T>();
    for (int64_t r = 0; r < rows; ++r)
      for (int64_t x = 0; x < w; ++x) d[r * w + x] = s[r * w + (w - 1 - x)];
  });
  return out;
}

void bgr_to_rgb_chw(const cv::Mat& bgr, float* dst) {
  if (bgr.type() != CV_8UC3) throw std::invalid_argument("bgr_to_rgb_chw: expected an 8-bit 3-channel image");
  const int h = bgr.rows, w = bgr.cols;
  const int64_t plane = static_cast<int64_t>(h) * w;
  constexpr float k = 1.0f / 255.0f;
  for (int y = 0; y < h; ++y) {
    const uint8_t* p = bgr.ptr<uint8_t>(y);
    float* r = dst + static_cast<int64_t>(y) * w;
    for (int x = 0; x < w; ++x) {
      r[x] = p[3 * x + 2] * k;
      r[plane + x] = p[3 * x + 1] * k;
      r[2 * plane + x] = p[3 * x] * k;
    }
  }
}

}  // namespace auxft::data
