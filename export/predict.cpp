// The detection pipeline (see export/predict.h).
#include "export/predict.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/npy.h"
#include "data/files.h"
#include "data/image.h"
#include "data/letterbox.h"
#include "export/draw_detections.h"

namespace auxft::data {
namespace {
using Clock = std::chrono::steady_clock;
double ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }

// "2 persons, 1 bus" (ultralytics' verbose line, with a plain plural 's').
std::string summary_line(const std::vector<nn::Detection>& dets, const std::vector<std::string>& names) {
  std::map<int, int> count;
  for (const auto& d : dets) ++count[d.cls];
  std::string s;
  for (const auto& [c, n] : count) {
    const std::string name = c < static_cast<int>(names.size()) ? names[c] : "class" + std::to_string(c);
    s += (s.empty() ? "" : ", ") + std::to_string(n) + " " + name + (n > 1 ? "s" : "");
  }
  return s.empty() ? "(no detections)" : s;
}

struct PreparedInput {
  cv::Mat img;  // as decoded (BGR)
  Tensor x;     // letterboxed network input [1, 3, H, W]
};

// Decodes and letterboxes one file. Throws std::runtime_error naming the file
// for whatever is the image's own fault (missing, empty, corrupt, or so thin
// that a side scales to 0 pixels), which the caller reports and skips.
PreparedInput prepare_input(const std::string& path, int imgsz, const LetterboxOptions& lb) {
  PreparedInput in;
  in.img = read_image(path);
  try {
    in.x = image_to_tensor(letterbox(in.img, imgsz, imgsz, lb).image);
  } catch (const std::exception& e) {
    throw std::runtime_error("cannot use image '" + path + "': " + e.what());
  }
  return in;
}
}  // namespace

PredictSummary predict_files(nn::YoloV8& model, const std::vector<std::filesystem::path>& files,
                             const PredictOptions& opt, std::FILE* log) {
  if (opt.imgsz <= 0 || opt.imgsz % 32 != 0)
    throw std::invalid_argument("predict: imgsz " + std::to_string(opt.imgsz) + " must be a positive multiple of 32");
  model.eval();
  std::filesystem::create_directories(opt.out / "labels");
  LetterboxOptions lb;
  lb.auto_rect = opt.rect;
  PredictSummary sum;
  for (size_t i = 0; i < files.size(); ++i) {
    const std::string path = files[i].string();
    const auto t0 = Clock::now();
    PreparedInput in;
    try {
      in = prepare_input(path, opt.imgsz, lb);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "image %zu/%zu %s: skipped: %s\n", i + 1, files.size(), path.c_str(), e.what());
      sum.skipped.push_back(path + ": " + e.what());
      continue;
    }
    cv::Mat& img = in.img;
    const Tensor& x = in.x;
    const auto t1 = Clock::now();
    Tensor y;
    {
      NoGradGuard no_grad;
      y = model.forward(x).y;
    }
    const auto t2 = Clock::now();
    std::vector<nn::Detection> dets = nn::non_max_suppression(y, opt.nms)[0];
    nn::scale_boxes(dets, x.size(2), x.size(3), img.rows, img.cols);

    std::string txt;
    for (const auto& d : dets) txt += nn::yolo_txt_line(d, img.rows, img.cols) + "\n";
    write_file_atomic(opt.out / "labels" / (files[i].stem().string() + ".txt"), txt);
    exporting::draw_detections(img, dets, opt.names);
    write_image_atomic(opt.out / files[i].filename(), img);
    if (!opt.save_raw.empty()) {
      std::filesystem::path raw = opt.save_raw;
      if (files.size() > 1)
        raw = raw.parent_path() / (raw.stem().string() + "_" + files[i].stem().string() + ".npy");
      if (raw.has_parent_path()) std::filesystem::create_directories(raw.parent_path());
      save_npy(raw.string(), y);
    }
    const auto t3 = Clock::now();
    sum.ms_pre += ms(t0, t1);
    sum.ms_inf += ms(t1, t2);
    sum.ms_post += ms(t2, t3);
    sum.last_h = x.size(2);
    sum.last_w = x.size(3);
    ++sum.done;
    if (log)
      std::fprintf(log, "image %zu/%zu %s: %lldx%lld %s, %.1fms\n", i + 1, files.size(), path.c_str(),
                   static_cast<long long>(x.size(2)), static_cast<long long>(x.size(3)),
                   summary_line(dets, opt.names).c_str(), ms(t1, t2));
  }
  return sum;
}

std::vector<std::filesystem::path> list_sources(const std::string& source) {
  const std::filesystem::path p(source);
  if (std::filesystem::is_regular_file(p)) return {p};
  if (!std::filesystem::is_directory(p)) throw std::runtime_error("source " + source + ": no such file or directory");
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(p))
    if (e.is_regular_file() && is_image_file(e.path())) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  if (files.empty()) throw std::runtime_error("source " + source + ": no images found");
  return files;
}

}  // namespace auxft::data
