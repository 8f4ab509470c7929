#include "data/mosaic.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace auxft::data {
namespace {

// Where tile i lands: the canvas rectangle a and the tile rectangle b of the
// same size (ultralytics' x1a..y2b; an empty tile gives empty rectangles).
struct Placement {
  int x1a, y1a, x2a, y2a, x1b, y1b, x2b, y2b;
};

Placement place(int i, int w, int h, int s, int xc, int yc) {
  Placement p{};
  if (i == 0) {  // top left
    p = {std::max(xc - w, 0), std::max(yc - h, 0), xc, yc, 0, 0, w, h};
    p.x1b = w - (p.x2a - p.x1a), p.y1b = h - (p.y2a - p.y1a);
  } else if (i == 1) {  // top right
    p = {xc, std::max(yc - h, 0), std::min(xc + w, s * 2), yc, 0, 0, 0, h};
    p.y1b = h - (p.y2a - p.y1a), p.x2b = std::min(w, p.x2a - p.x1a);
  } else if (i == 2) {  // bottom left
    p = {std::max(xc - w, 0), yc, xc, std::min(s * 2, yc + h), 0, 0, w, 0};
    p.x1b = w - (p.x2a - p.x1a), p.y2b = std::min(p.y2a - p.y1a, h);
  } else {  // bottom right
    p = {xc, yc, std::min(xc + w, s * 2), std::min(s * 2, yc + h), 0, 0, 0, 0};
    p.x2b = std::min(w, p.x2a - p.x1a), p.y2b = std::min(p.y2a - p.y1a, h);
  }
  return p;
}

void check_tile(const MosaicTile& t, int i, int s) {
  if (t.image.empty()) return;
  if (t.image.type() != CV_8UC3)
    throw std::invalid_argument("mosaic4: tile " + std::to_string(i) + " is not an 8-bit 3-channel image");
  if (t.image.cols > s || t.image.rows > s)
    throw std::invalid_argument("mosaic4: tile " + std::to_string(i) + " is " + std::to_string(t.image.cols) + "x" +
                                std::to_string(t.image.rows) + ", larger than S = " + std::to_string(s));
}

}  // namespace

MosaicCentre draw_mosaic_centre(int S, Generator& g) {
  if (S < 2 || S % 2) throw std::invalid_argument("draw_mosaic_centre: S must be even and >= 2, got " + std::to_string(S));
  // border = -S/2: U(-border, 2S + border); int() truncates (positive here).
  const double lo = S / 2, hi = 2 * S - S / 2;
  MosaicCentre c;
  c.yc = static_cast<int>(g.uniform(lo, hi));
  c.xc = static_cast<int>(g.uniform(lo, hi));
  return c;
}

MosaicCanvas mosaic4(const std::array<MosaicTile, 4>& tiles, int S, MosaicCentre centre) {
  const int s2 = 2 * S;
  if (centre.xc < 0 || centre.xc > s2 || centre.yc < 0 || centre.yc > s2)
    throw std::invalid_argument("mosaic4: centre (" + std::to_string(centre.xc) + ", " + std::to_string(centre.yc) +
                                ") outside the " + std::to_string(s2) + " canvas");
  MosaicCanvas out;
  out.image = cv::Mat(s2, s2, CV_8UC3, cv::Scalar(114, 114, 114));
  for (int i = 0; i < 4; ++i) {
    const MosaicTile& t = tiles[static_cast<size_t>(i)];
    check_tile(t, i, S);
    if (t.image.empty()) continue;
    const int w = t.image.cols, h = t.image.rows;
    const Placement p = place(i, w, h, S, centre.xc, centre.yc);
    if (p.x2a > p.x1a && p.y2a > p.y1a)  // img4[y1a:y2a, x1a:x2a] = img[y1b:y2b, x1b:x2b]
      t.image(cv::Range(p.y1b, p.y2b), cv::Range(p.x1b, p.x2b))
          .copyTo(out.image(cv::Range(p.y1a, p.y2a), cv::Range(p.x1a, p.x2a)));
    const float padw = static_cast<float>(p.x1a - p.x1b), padh = static_cast<float>(p.y1a - p.y1b);
    for (const Box& b : t.boxes) {
      PixelBox q = to_pixel_box(b, w, h);
      q.x1 += padw, q.x2 += padw, q.y1 += padh, q.y2 += padh;
      // Instances.clip(2S, 2S), then remove_zero_area_boxes (area > 0).
      const float lim = static_cast<float>(s2);
      q.x1 = std::clamp(q.x1, 0.0f, lim), q.x2 = std::clamp(q.x2, 0.0f, lim);
      q.y1 = std::clamp(q.y1, 0.0f, lim), q.y2 = std::clamp(q.y2, 0.0f, lim);
      if (q.width() * q.height() > 0) out.boxes.push_back(q);
    }
  }
  return out;
}

}  // namespace auxft::data
