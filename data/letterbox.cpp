// LetterBox (see data/letterbox.h).
#include "data/letterbox.h"

#include <cmath>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>

namespace auxft::data {

namespace {
// Python's round(): ties to even (nearbyint in the default rounding mode).
int py_round(double v) { return static_cast<int>(std::nearbyint(v)); }
}  // namespace

Letterboxed letterbox(const cv::Mat& img, int new_h, int new_w, const LetterboxOptions& opt) {
  if (img.empty() || new_h <= 0 || new_w <= 0)
    throw std::invalid_argument("letterbox: empty image or target " + std::to_string(new_h) + "x" +
                                std::to_string(new_w));
  const int h = img.rows, w = img.cols;
  double r = std::min(double(new_h) / h, double(new_w) / w);
  if (!opt.scaleup) r = std::min(r, 1.0);
  Letterboxed out;
  out.ratio_w = out.ratio_h = r;
  int uw = py_round(w * r), uh = py_round(h * r);
  double dw = new_w - uw, dh = new_h - uh;
  if (opt.auto_rect) {
    dw = std::fmod(dw, double(opt.stride));
    dh = std::fmod(dh, double(opt.stride));
  } else if (opt.scale_fill) {
    dw = dh = 0;
    uw = new_w;
    uh = new_h;
    out.ratio_w = double(new_w) / w;
    out.ratio_h = double(new_h) / h;
  }
  // A very thin image (4000x1 into 640: 0.16 rows) would resize to an empty
  // Mat, which cv::resize rejects with an assertion; say what happened instead.
  if (uw < 1 || uh < 1)
    throw std::invalid_argument("letterbox: a " + std::to_string(w) + "x" + std::to_string(h) +
                                " (w x h) image scales to " + std::to_string(uw) + "x" + std::to_string(uh) +
                                " for a " + std::to_string(new_w) + "x" + std::to_string(new_h) +
                                " input: a side rounds to 0 pixels");
  if (opt.center) {
    dw /= 2;
    dh /= 2;
  }
  cv::Mat resized;
  if (uw != w || uh != h)
    cv::resize(img, resized, cv::Size(uw, uh), 0, 0, cv::INTER_LINEAR);
  else
    resized = img;
  out.dw = dw;
  out.dh = dh;
  out.top = opt.center ? py_round(dh - 0.1) : 0;
  out.bottom = py_round(dh + 0.1);
  out.left = opt.center ? py_round(dw - 0.1) : 0;
  out.right = py_round(dw + 0.1);
  const cv::Scalar pad(opt.pad_value, opt.pad_value, opt.pad_value);
  cv::copyMakeBorder(resized, out.image, out.top, out.bottom, out.left, out.right, cv::BORDER_CONSTANT, pad);
  return out;
}

}  // namespace auxft::data
