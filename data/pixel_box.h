// Pixel-space boxes for the geometric augmentations (data/mosaic.h,
// data/random_perspective.h). ultralytics runs Mosaic and RandomPerspective on
// `Instances` in pixel xyxy, float32; we do the same so that the clipping and
// the box_candidates thresholds (2 px) act on the same numbers. Conversions:
// normalised cx,cy,w,h over a W x H image <-> pixel x1,y1,x2,y2, in float as
// numpy float32 does (xywh2xyxy, then denormalize; Format's normalize).
#pragma once

#include <vector>

#include "data/labels.h"

namespace auxft::data {

struct PixelBox {
  int cls = 0;
  float x1 = 0, y1 = 0, x2 = 0, y2 = 0;
  float width() const { return x2 - x1; }
  float height() const { return y2 - y1; }
};

// ultralytics convert_bbox('xyxy') then denormalize(w, h).
inline PixelBox to_pixel_box(const Box& b, int w, int h) {
  const float hw = b.w / 2, hh = b.h / 2;
  return {b.cls, (b.cx - hw) * w, (b.cy - hh) * h, (b.cx + hw) * w, (b.cy + hh) * h};
}

// ultralytics Format: xyxy -> xywh, normalised by the final image size.
inline Box to_normalised_box(const PixelBox& p, int w, int h) {
  Box b;
  b.cls = p.cls;
  b.cx = (p.x1 + p.x2) / 2 / w;
  b.cy = (p.y1 + p.y2) / 2 / h;
  b.w = (p.x2 - p.x1) / w;
  b.h = (p.y2 - p.y1) / h;
  return b;
}

inline std::vector<PixelBox> to_pixel_boxes(const std::vector<Box>& boxes, int w, int h) {
  std::vector<PixelBox> out;
  out.reserve(boxes.size());
  for (const Box& b : boxes) out.push_back(to_pixel_box(b, w, h));
  return out;
}

inline std::vector<Box> to_normalised_boxes(const std::vector<PixelBox>& boxes, int w, int h) {
  std::vector<Box> out;
  out.reserve(boxes.size());
  for (const PixelBox& p : boxes) out.push_back(to_normalised_box(p, w, h));
  return out;
}

}  // namespace auxft::data
