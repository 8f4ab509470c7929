// The one predict pipeline over a Detector (export/detector.h):
//   1. letterbox        prepare_input (export/predict_input.h)
//   2. forward          Detector::forward, eval mode, no-grad
//   3. NMS              select_detections (ultralytics non_max_suppression,
//                       spec 8), optionally after zeroing the scores of the
//                       classes not kept (eval fewshot --mask-extra)
//   4. scale back       scale_to_image (export/predict_input.h)
// predict_image runs all four. `auxft detect` runs it per file through
// predict_files; `auxft personalize` and the episodic evaluation run the same
// stages with the features pooled on the input-pixel boxes between 3 and 4
// (personalize/features.h).
//
// predict_files (ultralytics predict, spec 8 and ecosystem 1.9), per image or
// video frame (sources: export/predict_source.h):
//   <out>/<image file name>     the image with boxes, class names and scores
//   <out>/<video stem>.mp4      a video's annotated frames
//   <out>/labels/<stem>.txt     "class cx cy w h conf" rows, normalised
//   <out>/crops/<name>/<stem>.jpg  with save_crop, each box (grown 2 % + 10 px)
//   raw .npy (optional)         the head output [1, 4 + nc, N] float32
// (<stem> of a video frame: <video stem>_<frame>.) An image that cannot be
// read, or cannot be letterboxed (a side that scales to 0 pixels, e.g.
// 4000x1), and a video that does not open are reported and skipped; the rest go on.
#pragma once

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "export/detector.h"
#include "export/predict_input.h"
#include "export/predict_source.h"
#include "nn/yolo/postprocess.h"

namespace auxft::exporting {

struct PipelineOptions {
  InputOptions input;             // letterbox style, imgsz, rect
  nn::NmsOptions nms;             // conf 0.25, iou 0.7, max_det 300 by default
  std::vector<int> keep_classes;  // before NMS, zero the scores of every other class; empty = keep all
  bool with_r1 = false;           // also run the Translator (R1 in the output)
};

// Stage 3: y [1, 4 + nc, A] -> detections in input pixels (not clipped).
std::vector<nn::Detection> select_detections(const Tensor& y, const nn::NmsOptions& nms,
                                             const std::vector<int>& keep_classes = {});

// The per-image stdout summary: "2 persons, 1 bus" (ultralytics' verbose line,
// with a plain plural 's'), "(no detections)"; names written with
// util::printable (a class name is data: no raw control byte reaches the terminal).
std::string summary_line(const std::vector<nn::Detection>& dets, const std::vector<std::string>& names);

struct ImagePrediction {
  NetworkInput input;                  // the letterboxed tensor and its geometry
  DetectorOutput out;                  // y, feats (and r1 when asked)
  std::vector<nn::Detection> on_input; // after NMS, in input pixels
  std::vector<nn::Detection> dets;     // the same, in the image's pixels (clipped)
  double ms_pre = 0, ms_inf = 0, ms_post = 0;  // letterbox, forward, NMS + scale back
};

// Stages 1-4 on one image (opt.input says how to letterbox). Throws
// std::invalid_argument when the image cannot be letterboxed (empty, or a
// side that scales to 0 pixels).
ImagePrediction predict_image(Detector& det, const cv::Mat& bgr, const PipelineOptions& opt);
// Stages 2-4 on an input prepared by prepare_input (ms_pre stays 0).
ImagePrediction predict_input(Detector& det, NetworkInput input, const PipelineOptions& opt);

struct PredictOptions {
  int imgsz = 640;
  bool rect = false;              // minimal stride-32 rectangle instead of the imgsz square
  nn::NmsOptions nms;             // conf 0.25, iou 0.7, max_det 300; classes: keep only these (--classes)
  std::filesystem::path out;      // existing or creatable folder
  std::string save_raw;           // FILE.npy; FILE_<stem>.npy per image when several
  std::vector<std::string> names; // class names (missing ones print as class<i>)
  int line_width = 0;             // box line width in pixels; 0 = ultralytics' default for the image size
  bool save_crop = false;         // <out>/crops/<name>/<stem>.jpg per box
};

struct PredictSummary {
  int done = 0;                      // images and video frames processed
  std::vector<std::string> skipped;  // "path: reason" (unreadable or degenerate images)
  double ms_pre = 0, ms_inf = 0, ms_post = 0;  // totals over the done images
  int64_t last_h = 0, last_w = 0;             // network input shape of the last image
};

// Runs the detector on the files in order with the ultralytics letterbox;
// progress lines go to log (stdout by default), skipped files to stderr.
PredictSummary predict_files(Detector& det, const std::vector<std::filesystem::path>& files,
                             const PredictOptions& opt, std::FILE* log = stdout);

}  // namespace auxft::exporting
