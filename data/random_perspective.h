// RandomPerspective of ultralytics 8.0.x (yolov8.md §6.3 step 3), forward
// only, on OpenCV BGR uint8 images and pixel xyxy boxes:
//  - output size = input size + 2 * border (border -S/2 after a 2S mosaic ->
//    S x S; 0 for a letterboxed S x S canvas);
//  - M = T @ S @ R @ P @ C in float32 as numpy (`affine_transform`), with the
//    draws in its order: P[2,0], P[2,1] ~ U(-perspective, perspective); angle
//    a ~ U(-degrees, degrees), scale s ~ U(1 - scale, 1 + scale),
//    R[:2] = cv2.getRotationMatrix2D(center=(0, 0), angle=a, scale=s); shear
//    S[0,1], S[1,0] = tan(U(-shear, shear) deg); translation T[0,2], T[1,2] =
//    U(0.5 - translate, 0.5 + translate) * output width, height; C moves the
//    input centre to the origin;
//  - the image is warped with warpAffine (warpPerspective when the option
//    perspective != 0), INTER_LINEAR, border (114, 114, 114), unless the border
//    is 0 and M is the identity;
//  - boxes (`apply_bboxes`): the 4 corners through M (divided by w when
//    perspective), their min/max box, clipped to the output (`clip`); then
//    `box_candidates` against the input boxes scaled by s drops boxes.
#pragma once

#include <opencv2/core.hpp>

#include <vector>

#include "core/random.h"
#include "data/pixel_box.h"

namespace auxft::data {

struct PerspectiveOptions {  // ultralytics hyp names and defaults (default.yaml)
  double degrees = 0, translate = 0.1, scale = 0.5, shear = 0, perspective = 0;
};

// The random values of one call, in draw order.
struct PerspectiveDraws {
  double perspective_x = 0, perspective_y = 0;  // P[2,0], P[2,1]
  double angle = 0;                             // degrees, counter-clockwise (OpenCV)
  double scale = 1;
  double shear_x = 0, shear_y = 0;              // degrees
  double translate_x = 0.5, translate_y = 0.5;  // fractions of the output size
};

// Eight draws from g in ultralytics' order (each drawn even when its range is 0).
PerspectiveDraws draw_perspective(const PerspectiveOptions& opt, Generator& g);

// M (float32) for an in_w x in_h input and an out_w x out_h output.
cv::Matx33f perspective_matrix(const PerspectiveDraws& d, int in_w, int in_h, int out_w, int out_h);

// ultralytics box_candidates(box1, box2, wh_thr=2, ar_thr=100, area_thr=0.1,
// eps=1e-16): box1 before (already scaled by s), box2 after the warp.
bool box_candidate(const PixelBox& before, const PixelBox& after, float wh_thr = 2, float ar_thr = 100,
                   float area_thr = 0.1f, float eps = 1e-16f);

// Corners of b through M, their min/max box (not clipped).
PixelBox transform_box(const PixelBox& b, const cv::Matx33f& M, bool perspective);

struct Warped {
  cv::Mat image;
  std::vector<PixelBox> boxes;  // clipped to the output, candidates only
};

// The whole step with given draws: image (in_w x in_h) -> (in + 2 border).
// Throws std::invalid_argument for an output side < 1.
Warped warp_perspective(const cv::Mat& bgr, const std::vector<PixelBox>& boxes, int border,
                        const PerspectiveDraws& d, bool perspective);

// draw_perspective then warp_perspective.
Warped random_perspective(const cv::Mat& bgr, const std::vector<PixelBox>& boxes, int border,
                          const PerspectiveOptions& opt, Generator& g);

}  // namespace auxft::data
