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
#include "util/printable.h"

namespace auxft::exporting {
namespace {
using Clock = std::chrono::steady_clock;
double ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }

std::string class_name(int c, const std::vector<std::string>& names) {
  return c >= 0 && c < static_cast<int>(names.size()) ? names[c] : "class" + std::to_string(c);
}

}  // namespace

std::string summary_line(const std::vector<nn::Detection>& dets, const std::vector<std::string>& names) {
  std::map<int, int> count;
  for (const auto& d : dets) ++count[d.cls];
  std::string s;
  for (const auto& [c, n] : count) {
    s += (s.empty() ? "" : ", ") + std::to_string(n) + " " + util::printable(class_name(c, names)) + (n > 1 ? "s" : "");
  }
  return s.empty() ? "(no detections)" : s;
}

namespace {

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

// The outputs of one image or video frame: label rows, crops, the annotated picture, the raw head output.
void write_outputs(const SourceFrame& f, size_t n_files, AnnotatedOutput& pictures, const ImagePrediction& p,
                   const PredictOptions& opt) {
  const std::string stem = f.stem();
  const cv::Mat& img = f.image;
  std::string txt;
  for (const auto& d : p.dets) txt += nn::yolo_txt_line(d, img.rows, img.cols) + "\n";
  util::write_file_if_changed(opt.out / "labels" / (stem + ".txt"), txt);
  if (opt.save_crop)
    for (const auto& d : p.dets) save_crop(opt.out, class_name(d.cls, opt.names), stem, img, d);
  cv::Mat annotated = img.clone();
  draw_detections(annotated, p.dets, opt.names, opt.line_width);
  pictures.write(f, annotated);
  if (opt.save_raw.empty()) return;
  std::filesystem::path raw = opt.save_raw;
  if (n_files > 1 || f.is_video()) raw = raw.parent_path() / (raw.stem().string() + "_" + stem + ".npy");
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
  AnnotatedOutput pictures(opt.out);
  auto skip = [&](const std::filesystem::path& path, const std::string& why) {
    std::fprintf(stderr, "%s: skipped: %s\n", path.string().c_str(), why.c_str());
    sum.skipped.push_back(path.string() + ": " + why);
  };
  for_each_frame(
      files,
      [&](const SourceFrame& f, size_t i) {
        const auto t0 = Clock::now();
        // An image so thin that a side scales to 0 pixels is the image's fault: reported by name and skipped.
        NetworkInput in;
        try {
          in = prepare_input(f.image, po.input);
        } catch (const std::exception& e) {
          skip(f.path, std::string("cannot use image '") + f.path.string() + "': " + e.what());
          return;
        }
        const double ms_pre = ms(t0, Clock::now());
        const ImagePrediction p = predict_input(det, std::move(in), po);
        const auto t2 = Clock::now();
        write_outputs(f, files.size(), pictures, p, opt);
        sum.ms_pre += ms_pre;
        sum.ms_inf += p.ms_inf;
        sum.ms_post += p.ms_post + ms(t2, Clock::now());
        sum.last_h = p.input.x.size(2);
        sum.last_w = p.input.x.size(3);
        ++sum.done;
        if (log)
          std::fprintf(log, "%s: %lldx%lld %s, %.1fms\n", f.describe(i, files.size()).c_str(),
                       static_cast<long long>(sum.last_h), static_cast<long long>(sum.last_w),
                       summary_line(p.dets, opt.names).c_str(), p.ms_inf);
      },
      skip);
  pictures.close();  // commits the last annotated video (export/predict_source.h)
  return sum;
}

}  // namespace auxft::exporting
