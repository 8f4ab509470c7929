#include "train/box_ops.h"

#include "core/autograd/grad_mode.h"
#include "core/ops/ops.h"

namespace auxft::train {
namespace {

// Coordinate k of [..., 4] boxes as a [...] tensor (a view).
Tensor coord(const Tensor& boxes, int64_t k) { return squeeze(narrow(boxes, -1, k, 1), -1); }

}  // namespace

Tensor ciou(const Tensor& box1, const Tensor& box2) {
  if (box1.shape() != box2.shape() || box1.dim() < 1 || box1.shape().back() != 4)
    shape_error("ciou", "boxes must both be [..., 4], got " + shape_str(box1.shape()) + " and " +
                            shape_str(box2.shape()));
  const double eps = kCiouEps;
  Tensor x1 = coord(box1, 0), y1 = coord(box1, 1), x2 = coord(box1, 2), y2 = coord(box1, 3);
  Tensor u1 = coord(box2, 0), v1 = coord(box2, 1), u2 = coord(box2, 2), v2 = coord(box2, 3);
  Tensor w1 = x2 - x1, h1 = (y2 - y1) + eps;
  Tensor w2 = u2 - u1, h2 = (v2 - v1) + eps;
  Tensor inter = clamp(minimum(x2, u2) - maximum(x1, u1), 0.0) * clamp(minimum(y2, v2) - maximum(y1, v1), 0.0);
  Tensor uni = ((w1 * h1 + w2 * h2) - inter) + eps;
  Tensor iou = inter / uni;
  Tensor cw = maximum(x2, u2) - minimum(x1, u1);
  Tensor ch = maximum(y2, v2) - minimum(y1, v1);
  Tensor c2 = (cw * cw + ch * ch) + eps;
  Tensor dx = (u1 + u2) - (x1 + x2), dy = (v1 + v2) - (y1 + y2);
  Tensor rho2 = (dx * dx + dy * dy) * 0.25;
  Tensor da = atan(w2 / h2) - atan(w1 / h1);
  Tensor v = (da * da) * (4.0 / (M_PI * M_PI));
  Tensor alpha;
  {
    NoGradGuard no_grad;  // ultralytics computes alpha under torch.no_grad()
    alpha = (v / ((v - iou) + (1.0 + eps))).detach();
  }
  return iou - (rho2 / c2 + v * alpha);
}

}  // namespace auxft::train
