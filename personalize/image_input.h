// The AuXFT evaluation input (auxft.md §6.2) is the predict pipeline's
// auxft_eval letterbox (export/predict_input.h): long side to imgsz
// (INTER_AREA shrinking, INTER_LINEAR enlarging), letterboxed to
// imgsz x imgsz with 114 padding, RGB /255 CHW. Here: its options, and the
// maps between the canvas and the original image that clean_predictions
// (§6.6) and enrolment use, on PixelBox.
#pragma once

#include "data/labels.h"
#include "data/transforms.h"
#include "export/predict_input.h"
#include "personalize/ddfp.h"

namespace auxft::personalize {

// {auxft_eval, imgsz}: what the personalizer and the episodic evaluation feed the detector.
exporting::InputOptions eval_input(int imgsz);

// A label box (normalised cx, cy, w, h of the original image) on the canvas,
// in pixels, as the reference's xyxy(bboxes) * imgsz.
PixelBox label_to_canvas(const data::Box& b, const data::Letterbox& lb);

// clean_predictions' un-letterbox: subtract (left, top), divide by the gain
// resized_h / orig_h, clip x to [0, w0] and y to [0, h0].
PixelBox canvas_to_original(const PixelBox& b, const data::Letterbox& lb);

// Canvas <- original pixels (for a user's box on the original image).
PixelBox original_to_canvas(const PixelBox& b, const data::Letterbox& lb);

}  // namespace auxft::personalize
