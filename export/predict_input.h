// Stage 1 and 4 of the predict pipeline (export/predict.h): an image ->
// the network input, and boxes on that input -> the image's pixels. Two
// letterboxes are in use, each with its own way back:
//   ultralytics  LetterBox (data/letterbox.h, spec 6.2): resize by
//                min(S/h, S/w) with INTER_LINEAR, pad with 114 to the
//                imgsz square (or, with rect, the minimal stride-32
//                rectangle); back by nn::scale_boxes. `auxft detect`.
//   auxft_eval   the AuXFT evaluation preprocessing (auxft.md §6.2): long
//                side to imgsz (INTER_AREA shrinking, INTER_LINEAR
//                enlarging), centred 114 padding to the imgsz square; back
//                by clean_predictions' un-letterbox (§6.6). `auxft
//                personalize` and `auxft eval fewshot` (the reference's numbers).
// Both give RGB /255 CHW float32 [1, 3, H, W].
#pragma once

#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "core/tensor.h"
#include "data/transforms.h"
#include "nn/yolo/postprocess.h"

namespace auxft::exporting {

enum class InputStyle { ultralytics, auxft_eval };

struct InputOptions {
  InputStyle style = InputStyle::ultralytics;
  int imgsz = 640;
  bool rect = false;  // ultralytics only: minimal stride-32 rectangle instead of the imgsz square
};

// Where the network input sits in the image.
struct InputGeometry {
  InputStyle style = InputStyle::ultralytics;
  int64_t image_h = 0, image_w = 0;  // the image as given
  int64_t input_h = 0, input_w = 0;  // the network input
  data::Letterbox lb;                // auxft_eval: the canvas (orig, resized size, padding)
};

struct NetworkInput {
  Tensor x;  // [1, 3, input_h, input_w] float32 RGB in [0, 1]
  InputGeometry geometry;
};

// Throws std::invalid_argument for an empty image, or one that cannot be
// letterboxed (ultralytics: a side that scales to 0 pixels, e.g. 4000x1 at 640).
NetworkInput prepare_input(const cv::Mat& bgr, const InputOptions& opt);

// Boxes in network-input pixels -> the image's pixels, clipped to it, by the
// style's own rule (see above).
void scale_to_image(std::vector<nn::Detection>& dets, const InputGeometry& g);

// The auxft_eval maps of one xyxy box, in place: canvas -> image subtracts
// (left, top), divides by the gain resized_h / orig_h and clips x to
// [0, orig_w], y to [0, orig_h]; image -> canvas is its inverse (no clipping).
void canvas_to_image(float& x0, float& y0, float& x1, float& y1, const data::Letterbox& lb);
void image_to_canvas(float& x0, float& y0, float& x1, float& y1, const data::Letterbox& lb);

}  // namespace auxft::exporting
