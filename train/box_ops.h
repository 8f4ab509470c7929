// Box geometry shared by the assigner (plain numbers, no tape) and the loss
// (engine tensors, differentiable): CIoU exactly as ultralytics implements
// bbox_iou(..., xywh=False, CIoU=True) (spec yolov8.md §5).
#pragma once

#include <cmath>

#include "core/tensor.h"

namespace auxft::train {

constexpr double kCiouEps = 1e-7;

// CIoU of two xyxy boxes. eps on the heights only; alpha is a constant.
template <typename T>
T ciou(const T* b1, const T* b2) {
  const T eps = T(kCiouEps);
  const T w1 = b1[2] - b1[0], h1 = b1[3] - b1[1] + eps;
  const T w2 = b2[2] - b2[0], h2 = b2[3] - b2[1] + eps;
  const T iw = std::max(std::min(b1[2], b2[2]) - std::max(b1[0], b2[0]), T(0));
  const T ih = std::max(std::min(b1[3], b2[3]) - std::max(b1[1], b2[1]), T(0));
  const T inter = iw * ih;
  const T uni = w1 * h1 + w2 * h2 - inter + eps;
  const T iou = inter / uni;
  const T cw = std::max(b1[2], b2[2]) - std::min(b1[0], b2[0]);
  const T ch = std::max(b1[3], b2[3]) - std::min(b1[1], b2[1]);
  const T c2 = cw * cw + ch * ch + eps;
  const T dx = b2[0] + b2[2] - b1[0] - b1[2], dy = b2[1] + b2[3] - b1[1] - b1[3];
  const T rho2 = (dx * dx + dy * dy) / T(4);
  const T da = std::atan(w2 / h2) - std::atan(w1 / h1);
  const T v = T(4.0 / (M_PI * M_PI)) * da * da;
  const T alpha = v / (v - iou + T(1) + eps);
  return iou - (rho2 / c2 + v * alpha);
}

// The same on tensors [..., 4] -> [...], through the tape (alpha detached).
Tensor ciou(const Tensor& box1, const Tensor& box2);

}  // namespace auxft::train
