// The predict pipeline (see export/predict.h).
#include "export/predict.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <stdexcept>

#include "core/npy.h"
#include "data/files.h"
#include "data/image.h"
#include "export/draw_detections.h"
#include "util/atomic_file.h"

namespace auxft::exporting {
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

// y [1, 4 + nc, A] with the class rows outside keep zeroed (a copy).
Tensor keep_only(const Tensor& y_in, const std::vector<int>& keep_classes) {
  Tensor y = y_in.contiguous_copy();
  const int64_t nc = y.size(1) - 4, A = y.size(2);
  std::vector<bool> keep(static_cast<size_t>(nc), false);
  for (int c : keep_classes)
    if (c >= 0 && c < nc) keep[static_cast<size_t>(c)] = true;
  float* p = y.data<float>();
  for (int64_t c = 0; c < nc; ++c)
    if (!keep[static_cast<size_t>(c)]) std::fill(p + (4 + c) * A, p + (5 + c) * A, 0.0f);
  return y;
}

// The outputs of one image: label rows, the annotated image, the raw head output.
void write_outputs(const std::filesystem::path& file, size_t n_files, cv::Mat& img, const ImagePrediction& p,
                   const PredictOptions& opt) {
  std::string txt;
  for (const auto& d : p.dets) txt += nn::yolo_txt_line(d, img.rows, img.cols) + "\n";
  util::write_file_if_changed(opt.out / "labels" / (file.stem().string() + ".txt"), txt);
  draw_detections(img, p.dets, opt.names);
  data::write_image_atomic(opt.out / file.filename(), img);
  if (opt.save_raw.empty()) return;
  std::filesystem::path raw = opt.save_raw;
  if (n_files > 1) raw = raw.parent_path() / (raw.stem().string() + "_" + file.stem().string() + ".npy");
  if (raw.has_parent_path()) std::filesystem::create_directories(raw.parent_path());
  save_npy(raw.string(), p.out.y);
}

}  // namespace

std::vector<nn::Detection> select_detections(const Tensor& y, const nn::NmsOptions& nms,
                                             const std::vector<int>& keep_classes) {
  return nn::non_max_suppression(keep_classes.empty() ? y : keep_only(y, keep_classes), nms).at(0);
}

ImagePrediction predict_input(Detector& det, NetworkInput input, const PipelineOptions& opt) {
  ImagePrediction p;
  p.input = std::move(input);
  const auto t0 = Clock::now();
  p.out = det.forward(p.input.x, opt.with_r1);
  const auto t1 = Clock::now();
  p.on_input = select_detections(p.out.y, opt.nms, opt.keep_classes);
  p.dets = p.on_input;
  scale_to_image(p.dets, p.input.geometry);
  p.ms_inf = ms(t0, t1);
  p.ms_post = ms(t1, Clock::now());
  return p;
}

ImagePrediction predict_image(Detector& det, const cv::Mat& bgr, const PipelineOptions& opt) {
  const auto t0 = Clock::now();
  NetworkInput in = prepare_input(bgr, opt.input);
  const double ms_pre = ms(t0, Clock::now());
  ImagePrediction p = predict_input(det, std::move(in), opt);
  p.ms_pre = ms_pre;
  return p;
}

PredictSummary predict_files(Detector& det, const std::vector<std::filesystem::path>& files,
                             const PredictOptions& opt, std::FILE* log) {
  if (opt.imgsz <= 0 || opt.imgsz % 32 != 0)
    throw std::invalid_argument("predict: imgsz " + std::to_string(opt.imgsz) + " must be a positive multiple of 32");
  std::filesystem::create_directories(opt.out / "labels");
  PipelineOptions po;
  po.input = {InputStyle::ultralytics, opt.imgsz, opt.rect};
  po.nms = opt.nms;
  PredictSummary sum;
  for (size_t i = 0; i < files.size(); ++i) {
    const std::string path = files[i].string();
    const auto t0 = Clock::now();
    // What is the image's own fault (missing, empty, corrupt, or so thin that
    // a side scales to 0 pixels) is reported by name and skipped.
    cv::Mat img;
    NetworkInput in;
    try {
      img = data::read_image(path);
      try {
        in = prepare_input(img, po.input);
      } catch (const std::exception& e) {
        throw std::runtime_error("cannot use image '" + path + "': " + e.what());
      }
    } catch (const std::exception& e) {
      std::fprintf(stderr, "image %zu/%zu %s: skipped: %s\n", i + 1, files.size(), path.c_str(), e.what());
      sum.skipped.push_back(path + ": " + e.what());
      continue;
    }
    const double ms_pre = ms(t0, Clock::now());
    const ImagePrediction p = predict_input(det, std::move(in), po);
    const auto t2 = Clock::now();
    write_outputs(files[i], files.size(), img, p, opt);
    sum.ms_pre += ms_pre;
    sum.ms_inf += p.ms_inf;
    sum.ms_post += p.ms_post + ms(t2, Clock::now());
    sum.last_h = p.input.x.size(2);
    sum.last_w = p.input.x.size(3);
    ++sum.done;
    if (log)
      std::fprintf(log, "image %zu/%zu %s: %lldx%lld %s, %.1fms\n", i + 1, files.size(), path.c_str(),
                   static_cast<long long>(sum.last_h), static_cast<long long>(sum.last_w),
                   summary_line(p.dets, opt.names).c_str(), p.ms_inf);
  }
  return sum;
}

std::vector<std::filesystem::path> list_sources(const std::string& source) {
  const std::filesystem::path p(source);
  if (std::filesystem::is_regular_file(p)) return {p};
  if (!std::filesystem::is_directory(p)) throw std::runtime_error("source " + source + ": no such file or directory");
  std::vector<std::filesystem::path> files;
  for (const auto& e : std::filesystem::directory_iterator(p))
    if (e.is_regular_file() && data::is_image_file(e.path())) files.push_back(e.path());
  std::sort(files.begin(), files.end());
  if (files.empty()) throw std::runtime_error("source " + source + ": no images found");
  return files;
}

}  // namespace auxft::exporting
