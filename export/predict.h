// The detection pipeline behind `auxft detect` (ultralytics predict, spec 8
// and ecosystem 1.9), as a library so it can be tested without the CLI:
// per image, letterbox -> RGB /255 tensor -> eval forward under no-grad ->
// NMS -> scale_boxes -> outputs:
//   <out>/<image file name>     the image with boxes, class names and scores
//   <out>/labels/<stem>.txt     "class cx cy w h conf" rows, normalised
//   raw .npy (optional)         the head output [1, 4 + nc, N] float32
// An image that cannot be read, or cannot be letterboxed (a side that scales
// to 0 pixels, e.g. 4000x1), is reported and skipped; the rest go on.
#pragma once

#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "nn/yolo/postprocess.h"
#include "nn/yolo/yolov8.h"

namespace auxft::data {

struct PredictOptions {
  int imgsz = 640;
  bool rect = false;              // minimal stride-32 rectangle instead of the imgsz square
  nn::NmsOptions nms;             // conf 0.25, iou 0.7, max_det 300 by default
  std::filesystem::path out;      // existing or creatable folder
  std::string save_raw;           // FILE.npy; FILE_<stem>.npy per image when several
  std::vector<std::string> names; // class names (missing ones print as class<i>)
};

struct PredictSummary {
  int done = 0;
  std::vector<std::string> skipped;  // "path: reason" (unreadable or degenerate images)
  double ms_pre = 0, ms_inf = 0, ms_post = 0;  // totals over the done images
  int64_t last_h = 0, last_w = 0;             // network input shape of the last image
};

// Runs the model (switched to eval mode) on the files in order; progress lines
// go to log (stdout by default), skipped files to stderr.
PredictSummary predict_files(nn::YoloV8& model, const std::vector<std::filesystem::path>& files,
                             const PredictOptions& opt, std::FILE* log = stdout);

// An image file, or the image files of a folder (not recursive), sorted.
// Throws std::runtime_error when there is nothing to process.
std::vector<std::filesystem::path> list_sources(const std::string& source);

}  // namespace auxft::data
