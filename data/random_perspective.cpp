#include "data/random_perspective.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace auxft::data {
namespace {

// numpy float32 a @ b, summed in index order.
cv::Matx33f matmul(const cv::Matx33f& a, const cv::Matx33f& b) {
  cv::Matx33f c;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      float s = 0;
      for (int k = 0; k < 3; ++k) s += a(i, k) * b(k, j);
      c(i, j) = s;
    }
  return c;
}

float tan_deg(double deg) { return static_cast<float>(std::tan(deg * std::numbers::pi / 180)); }

}  // namespace

PerspectiveDraws draw_perspective(const PerspectiveOptions& o, Generator& g) {
  PerspectiveDraws d;
  d.perspective_x = g.uniform(-o.perspective, o.perspective);
  d.perspective_y = g.uniform(-o.perspective, o.perspective);
  d.angle = g.uniform(-o.degrees, o.degrees);
  d.scale = g.uniform(1 - o.scale, 1 + o.scale);
  d.shear_x = g.uniform(-o.shear, o.shear);
  d.shear_y = g.uniform(-o.shear, o.shear);
  d.translate_x = g.uniform(0.5 - o.translate, 0.5 + o.translate);
  d.translate_y = g.uniform(0.5 - o.translate, 0.5 + o.translate);
  return d;
}

cv::Matx33f perspective_matrix(const PerspectiveDraws& d, int in_w, int in_h, int out_w, int out_h) {
  cv::Matx33f C = cv::Matx33f::eye(), P = C, R = C, S = C, T = C;
  C(0, 2) = -in_w / 2.0f;  // the input centre to the origin
  C(1, 2) = -in_h / 2.0f;
  P(2, 0) = static_cast<float>(d.perspective_x);
  P(2, 1) = static_cast<float>(d.perspective_y);
  const cv::Mat rot = cv::getRotationMatrix2D(cv::Point2f(0, 0), d.angle, d.scale);  // CV_64F 2x3
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j) R(i, j) = static_cast<float>(rot.at<double>(i, j));
  S(0, 1) = tan_deg(d.shear_x);
  S(1, 0) = tan_deg(d.shear_y);
  T(0, 2) = static_cast<float>(d.translate_x * out_w);
  T(1, 2) = static_cast<float>(d.translate_y * out_h);
  // M = T @ S @ R @ P @ C, evaluated left to right as numpy does.
  return matmul(matmul(matmul(matmul(T, S), R), P), C);
}

bool box_candidate(const PixelBox& before, const PixelBox& after, float wh_thr, float ar_thr, float area_thr,
                   float eps) {
  const float w1 = before.width(), h1 = before.height();
  const float w2 = after.width(), h2 = after.height();
  const float ar = std::max(w2 / (h2 + eps), h2 / (w2 + eps));
  return w2 > wh_thr && h2 > wh_thr && w2 * h2 / (w1 * h1 + eps) > area_thr && ar < ar_thr;
}

PixelBox transform_box(const PixelBox& b, const cv::Matx33f& M, bool perspective) {
  // apply_bboxes: corners x1y1, x2y2, x1y2, x2y1; xy @ M.T (then / z).
  const float cx[4] = {b.x1, b.x2, b.x1, b.x2}, cy[4] = {b.y1, b.y2, b.y2, b.y1};
  PixelBox out{b.cls, 0, 0, 0, 0};
  for (int k = 0; k < 4; ++k) {
    float x = cx[k] * M(0, 0) + cy[k] * M(0, 1) + M(0, 2);
    float y = cx[k] * M(1, 0) + cy[k] * M(1, 1) + M(1, 2);
    if (perspective) {
      const float z = cx[k] * M(2, 0) + cy[k] * M(2, 1) + M(2, 2);
      x /= z, y /= z;
    }
    out.x1 = k ? std::min(out.x1, x) : x, out.x2 = k ? std::max(out.x2, x) : x;
    out.y1 = k ? std::min(out.y1, y) : y, out.y2 = k ? std::max(out.y2, y) : y;
  }
  return out;
}

Warped warp_perspective(const cv::Mat& bgr, const std::vector<PixelBox>& boxes, int border, const PerspectiveDraws& d,
                        bool perspective) {
  const int out_w = bgr.cols + 2 * border, out_h = bgr.rows + 2 * border;
  if (out_w < 1 || out_h < 1)
    throw std::invalid_argument("random_perspective: border " + std::to_string(border) + " leaves no output for a " +
                                std::to_string(bgr.cols) + "x" + std::to_string(bgr.rows) + " image");
  const cv::Matx33f M = perspective_matrix(d, bgr.cols, bgr.rows, out_w, out_h);
  Warped out;
  if (border != 0 || M != cv::Matx33f::eye()) {
    const cv::Scalar grey(114, 114, 114);
    if (perspective)
      cv::warpPerspective(bgr, out.image, cv::Mat(M), cv::Size(out_w, out_h), cv::INTER_LINEAR, cv::BORDER_CONSTANT, grey);
    else
      cv::warpAffine(bgr, out.image, cv::Mat(M).rowRange(0, 2), cv::Size(out_w, out_h), cv::INTER_LINEAR,
                     cv::BORDER_CONSTANT, grey);
  } else {
    out.image = bgr.clone();
  }
  const float s = static_cast<float>(d.scale), fw = static_cast<float>(out_w), fh = static_cast<float>(out_h);
  for (const PixelBox& b : boxes) {
    PixelBox a = transform_box(b, M, perspective);
    a.x1 = std::clamp(a.x1, 0.0f, fw), a.x2 = std::clamp(a.x2, 0.0f, fw);  // Instances.clip(w, h)
    a.y1 = std::clamp(a.y1, 0.0f, fh), a.y2 = std::clamp(a.y2, 0.0f, fh);
    const PixelBox scaled{b.cls, b.x1 * s, b.y1 * s, b.x2 * s, b.y2 * s};  // instances.scale(s, s)
    if (box_candidate(scaled, a)) out.boxes.push_back(a);
  }
  return out;
}

Warped random_perspective(const cv::Mat& bgr, const std::vector<PixelBox>& boxes, int border,
                          const PerspectiveOptions& opt, Generator& g) {
  const PerspectiveDraws d = draw_perspective(opt, g);
  return warp_perspective(bgr, boxes, border, d, opt.perspective != 0);
}

}  // namespace auxft::data
