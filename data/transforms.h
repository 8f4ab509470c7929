// The per-image steps of the loader (yolov8.md §6, auxft.md §6.2), on
// OpenCV BGR uint8 images:
//  1. resize_long_side: long side to imgsz, new size min(ceil(w0*r), imgsz) x
//     min(ceil(h0*r), imgsz); INTER_LINEAR when augmenting, else INTER_AREA
//     when shrinking and INTER_LINEAR when enlarging;
//  2. letterbox_square: centred padding to imgsz x imgsz with (114,114,114),
//     top/left = round(d/2 - 0.1), bottom/right = round(d/2 + 0.1); no further
//     scaling (scaleup = False, as the AuXFT loaders do). It is nn's
//     ultralytics LetterBox (data/letterbox.h) with scaleup off;
//  3. boxes_to_canvas: normalised image boxes -> normalised canvas boxes,
//     shifted by the unrounded d/2 as ultralytics does;
//  4. the photometric and flip augmentations: HSV jitter and the horizontal
//     flip (which must flip a cached oracle target too).
// The geometric augmentations (mosaic, random perspective) are in
// data/mosaic.h and data/random_perspective.h; the loader (data/loader.h)
// runs all of them in the ultralytics order and refuses the geometric ones
// with a cached oracle target, which cannot follow the moved pixels.
#pragma once

#include <opencv2/core.hpp>

#include <vector>

#include "core/random.h"
#include "core/tensor.h"
#include "data/labels.h"

namespace auxft::data {

struct Letterbox {
  int orig_w = 0, orig_h = 0;        // the file's size
  int resized_w = 0, resized_h = 0;  // after resize_long_side
  int left = 0, top = 0;             // padding (pixels) before the image
  double pad_x = 0, pad_y = 0;       // the unrounded half paddings labels are shifted by
  int size = 0;                      // canvas side
};

// Step 1: the resized image (the input itself when its long side is imgsz).
cv::Mat resize_long_side(const cv::Mat& bgr, int imgsz, bool augment);
// Step 2: the imgsz x imgsz canvas; fills lb's resized size and padding.
cv::Mat letterbox_square(const cv::Mat& resized, int imgsz, Letterbox& lb);
// Boxes normalised to the original image -> normalised to the canvas.
std::vector<Box> boxes_to_canvas(const std::vector<Box>& boxes, const Letterbox& lb);

struct AugmentOptions {
  bool enabled = false;
  double fliplr = 0.5;                           // probability of a horizontal flip
  bool hsv = true;                               // HSV jitter on (off for cached oracle targets)
  double hsv_h = 0.015, hsv_s = 0.7, hsv_v = 0.4;  // ultralytics defaults
  // Geometric augmentations of ultralytics v8_transforms (yolov8.md 6.3). They
  // move pixels between oracle cells, so the loader refuses them together with
  // an oracle hook (a cached target): the teacher must see the augmented canvas.
  double mosaic = 0.0;             // probability of a 2x2 mosaic (ultralytics 1.0)
  bool random_perspective = false; // RandomPerspective after the mosaic / letterbox
  double degrees = 0, translate = 0.1, scale = 0.5, shear = 0, perspective = 0;
};

// ultralytics RandomHSV: gains g = U(-1,1)^3 * (h,s,v) + 1, then LUTs in
// OpenCV's uint8 HSV (H' = (x*g_h) mod 180, S', V' = clip(x*g, 0, 255)).
void hsv_jitter(cv::Mat& bgr, double hgain, double sgain, double vgain, Generator& g);

// Mirrors the image and the boxes (cx -> 1 - cx on the canvas) in place;
// hflip_target returns a flipped contiguous copy of an oracle target
// [C, h, w] or [B, C, h, w] (its last axis): the target of the flipped image.
void hflip_image(cv::Mat& bgr);
void hflip_boxes(std::vector<Box>& boxes);
Tensor hflip_target(const Tensor& t);

// BGR uint8 HxWx3 -> RGB float CHW in [0, 1], written to dst (3*H*W floats):
// image_to_tensor (data/image.h) without the allocation.
void bgr_to_rgb_chw(const cv::Mat& bgr, float* dst);

}  // namespace auxft::data
