// The 2x2 mosaic of ultralytics 8.0.x (`Mosaic._mosaic4`, yolov8.md §6.3
// step 1), forward only, on OpenCV BGR uint8 images:
//  - a 2S x 2S canvas filled with 114; the centre (xc, yc) drawn as
//    `yc, xc = (int(random.uniform(-x, 2 * s + x)) for x in self.border)`
//    with border -S/2, i.e. yc first, each int(U(S/2, 3S/2));
//  - tile 0 (the sample) ends at the centre (top left), tiles 1, 2, 3 go top
//    right, bottom left, bottom right, each cut where it leaves the canvas;
//  - boxes shift by padw = x1a - x1b, padh = y1a - y1b (`_update_labels`), are
//    clipped to [0, 2S] and those of zero area dropped (`_cat_labels`).
// Tiles are already resized as load_image does (long side S, keep ratio,
// INTER_LINEAR when augmenting: data/transforms.h resize_long_side).
//
// Partners: ultralytics draws the three partners with random.choices from a
// buffer of recently loaded images, per dataloader worker. The loader draws
// them uniformly from its whole sample set with the sample's own generator,
// so a mosaic depends only on (seed, epoch, index) and not on the workers or
// on which images happened to be loaded before (data/loader.h).
#pragma once

#include <opencv2/core.hpp>

#include <array>
#include <vector>

#include "core/random.h"
#include "data/labels.h"
#include "data/pixel_box.h"

namespace auxft::data {

struct MosaicTile {
  cv::Mat image;           // BGR uint8, long side <= S (an empty Mat leaves its quadrant at 114)
  std::vector<Box> boxes;  // normalised to this image
};

struct MosaicCanvas {
  cv::Mat image;                 // 2S x 2S BGR uint8
  std::vector<PixelBox> boxes;   // pixel xyxy on the canvas, clipped, none of zero area
};

struct MosaicCentre {
  int xc = 0, yc = 0;
};

// The centre draw (two draws: yc, then xc). S must be even (the border -S/2).
MosaicCentre draw_mosaic_centre(int S, Generator& g);

// Builds the mosaic of tiles (sample, top right, bottom left, bottom right)
// around the centre. Throws std::invalid_argument for a tile larger than S or
// not 8-bit 3-channel, or a centre outside [0, 2S].
MosaicCanvas mosaic4(const std::array<MosaicTile, 4>& tiles, int S, MosaicCentre centre);

}  // namespace auxft::data
