// YOLOv8 inference post-processing on plain arrays (no tape, no OpenCV):
// anchors, the reference decoding of the raw head maps, NMS exactly as
// ultralytics' non_max_suppression (8.0.225, spec section 8) and scale_boxes
// back to the original image.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "core/tensor.h"

namespace auxft::nn {

// make_anchors: for each level (H_l, W_l) with stride s_l, in level order and
// row-major inside a level, the anchor centre (x + offset, y + offset) in grid
// units and its stride. A = sum_l H_l * W_l.
struct Anchors {
  std::vector<float> x, y, stride;  // each of size A
  int64_t size() const { return static_cast<int64_t>(x.size()); }
};
Anchors make_anchors(const std::vector<std::array<int64_t, 2>>& level_hw, const std::vector<double>& strides,
                     double offset = 0.5);

// Reference decoding of the raw Detect maps [B, 4*reg_max + nc, H_l, W_l]
// into [B, 4 + nc, A] (cx, cy, w, h in input pixels, then sigmoid scores):
// DFL softmax expectation per side (l, t, r, b), dist2bbox, stride scaling.
// Same maths as Detect's eval forward, written as plain loops; the output
// has the maps' dtype.
Tensor decode_raw_maps(const std::vector<Tensor>& maps, int64_t nc, const std::vector<double>& strides,
                       int64_t reg_max = 16);

// One detection: corners in pixels, score, class id.
struct Detection {
  float x1 = 0, y1 = 0, x2 = 0, y2 = 0;
  float conf = 0;
  int cls = 0;
};

struct NmsOptions {
  float conf = 0.25f;         // keep scores strictly > conf
  float iou = 0.7f;           // drop boxes whose IoU with a kept one is strictly > iou
  bool multi_label = false;   // one row per (anchor, class) above conf (validation); ignored for nc = 1
  bool agnostic = false;      // class-agnostic NMS (no 7680 offset)
  std::vector<int> classes;   // keep only these classes (empty = all)
  int64_t max_det = 300;
  int64_t max_nms = 30000;    // rows kept (by score) before NMS
  float max_wh = 7680.0f;     // per-class offset added to the coordinates
};

// NMS for one image. pred points at [4 + nc, A] values (row r, anchor a at
// pred[r * row_stride + a]): xywh in input pixels, then class scores.
// Returns rows sorted by descending score, at most max_det.
std::vector<Detection> non_max_suppression(const float* pred, int64_t nc, int64_t anchors, int64_t row_stride,
                                           const NmsOptions& opt = {});
// Batched: y [B, 4 + nc, A] (f32 or f64) -> one list per image.
std::vector<std::vector<Detection>> non_max_suppression(const Tensor& y, const NmsOptions& opt = {});

// Greedy NMS as torchvision.ops.nms: indices of the kept boxes (xyxy), by
// descending score (stable order for ties); IoU = inter / union, no eps.
std::vector<int64_t> nms_indices(const std::vector<std::array<float, 4>>& boxes, const std::vector<float>& scores,
                                 float iou_threshold);

// Letterbox geometry: gain and (left, top) padding of the network input.
struct RatioPad {
  double gain;
  double pad_x, pad_y;
};
// scale_boxes: input frame (in_h, in_w) -> original image (h0, w0). Without
// ratio_pad: gain = min(in_h/h0, in_w/w0), pad = round((in - orig*gain)/2 - 0.1).
// Subtracts the padding, divides by the gain, clips x to [0, w0], y to [0, h0].
void scale_boxes(std::vector<Detection>& dets, int64_t in_h, int64_t in_w, int64_t h0, int64_t w0,
                 std::optional<RatioPad> ratio_pad = std::nullopt);

// One YOLO txt row "class cx cy w h conf", normalised by the image size,
// numbers as Python's '%g'.
std::string yolo_txt_line(const Detection& d, int64_t h0, int64_t w0);

}  // namespace auxft::nn
