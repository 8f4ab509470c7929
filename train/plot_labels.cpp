#include "train/plot_labels.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>

#include "data/yolo_dataset.h"
#include "train/plot_batches.h"
#include "train/plot_canvas.h"
#include "util/printable.h"

namespace auxft::train {
namespace {

constexpr int kPanel = 600, kBins = 50;

cv::Scalar density_color(double t) {  // white -> matplotlib blue
  const cv::Scalar hi = plotting::kBlue;
  return {255 + (hi[0] - 255) * t, 255 + (hi[1] - 255) * t, 255 + (hi[2] - 255) * t};
}

void class_histogram(cv::Mat& img, const cv::Rect& panel, const std::vector<data::Box>& boxes,
                     const std::vector<std::string>& names) {
  int64_t nc = static_cast<int64_t>(names.size());
  for (const data::Box& b : boxes) nc = std::max<int64_t>(nc, b.cls + 1);
  std::vector<double> counts(static_cast<size_t>(std::max<int64_t>(nc, 1)), 0.0);
  for (const data::Box& b : boxes)
    if (b.cls >= 0) counts[b.cls] += 1;
  const double top = *std::max_element(counts.begin(), counts.end());
  plotting::AxesStyle st;
  st.ylabel = "instances";
  st.xlabel = nc <= 30 ? "" : "class";
  st.grid = false;
  st.xticks = false;
  cv::Rect area = panel;
  if (nc <= 30) area.height -= 90;  // room for the vertical class names
  const plotting::Axes ax = plotting::draw_axes(img, area, -0.5, static_cast<double>(nc) - 0.5, 0, std::max(top * 1.05, 1.0), st);
  // The x ticks of draw_axes are numbers; bars take their names instead.
  for (int64_t c = 0; c < nc; ++c) {
    const cv::Point p0 = ax.to_px(c - 0.4, 0), p1 = ax.to_px(c + 0.4, counts[c]);
    cv::rectangle(img, cv::Rect(p0, p1), palette_color(c), cv::FILLED);
    if (nc <= 30) {
      const std::string name = c < static_cast<int64_t>(names.size()) ? util::printable(names[c]) : std::to_string(c);
      int base = 0;
      const int w = cv::getTextSize(name, plotting::kFont, 0.4, 1, &base).width;
      plotting::put_vertical(img, name.substr(0, 14), ax.to_px(c, 0).x, ax.frame.y + ax.frame.height + 28 + std::min(w, 100) / 2, 0.4);
    }
  }
}

void box_shapes(cv::Mat& img, const cv::Rect& panel, const std::vector<data::Box>& boxes) {
  const int side = std::min(panel.width, panel.height) - 40;
  const cv::Rect sq(panel.x + (panel.width - side) / 2, panel.y + (panel.height - side) / 2, side, side);
  cv::rectangle(img, sq, plotting::kGrey, 1);
  const size_t n = std::min<size_t>(boxes.size(), 1000);
  for (size_t i = 0; i < n; ++i) {
    const data::Box& b = boxes[i];
    const cv::Point c(sq.x + side / 2, sq.y + side / 2);
    const cv::Point d(static_cast<int>(b.w * side / 2), static_cast<int>(b.h * side / 2));
    cv::rectangle(img, c - d, c + d, palette_color(b.cls), 1, cv::LINE_AA);
  }
}

void density(cv::Mat& img, const cv::Rect& panel, const std::vector<double>& a, const std::vector<double>& b,
             const std::string& xlabel, const std::string& ylabel) {
  plotting::AxesStyle st;
  st.xlabel = xlabel;
  st.ylabel = ylabel;
  st.grid = false;
  const plotting::Axes ax = plotting::draw_axes(img, panel, 0, 1, 0, 1, st);
  const std::vector<int64_t> h = histogram_2d(a, b, kBins);
  const double top = static_cast<double>(std::max<int64_t>(1, *std::max_element(h.begin(), h.end())));
  for (int r = 0; r < kBins; ++r)
    for (int c = 0; c < kBins; ++c) {
      if (h[r * kBins + c] == 0) continue;
      const cv::Point p0 = ax.to_px(c / double(kBins), (r + 1) / double(kBins)), p1 = ax.to_px((c + 1) / double(kBins), r / double(kBins));
      // sqrt: a few crowded bins do not wash out the rest.
      cv::rectangle(img, cv::Rect(p0, p1), density_color(0.15 + 0.85 * std::sqrt(h[r * kBins + c] / top)), cv::FILLED);
    }
  cv::rectangle(img, ax.frame, plotting::kGrey, 1);
}

}  // namespace

std::vector<int64_t> histogram_2d(const std::vector<double>& a, const std::vector<double>& b, int bins) {
  std::vector<int64_t> h(static_cast<size_t>(bins * bins), 0);
  auto bin = [bins](double v) { return std::clamp(static_cast<int>(std::floor(v * bins)), 0, bins - 1); };
  for (size_t i = 0; i < a.size() && i < b.size(); ++i) h[bin(b[i]) * bins + bin(a[i])] += 1;
  return h;
}

void plot_labels(const std::string& path, const std::vector<data::Box>& boxes, const std::vector<std::string>& names) {
  cv::Mat img(2 * kPanel, 2 * kPanel, CV_8UC3, plotting::kWhite);
  std::vector<double> x, y, w, h;
  for (const data::Box& b : boxes) {
    x.push_back(b.cx), y.push_back(b.cy), w.push_back(b.w), h.push_back(b.h);
  }
  class_histogram(img, {0, 0, kPanel, kPanel}, boxes, names);
  box_shapes(img, {kPanel, 0, kPanel, kPanel}, boxes);
  density(img, {0, kPanel, kPanel, kPanel}, x, y, "x", "y");
  density(img, {kPanel, kPanel, kPanel, kPanel}, w, h, "width", "height");
  plotting::save_image(path, img);
}

void plot_split_labels(const std::string& path, const std::string& data_yaml, const std::string& split,
                       const data::DataYamlOptions& yaml_opt) {
  const data::DataYaml yaml = data::DataYaml::load(data_yaml, yaml_opt);
  data::ScanOptions so;
  so.quiet = true;
  const data::YoloDataset ds = data::YoloDataset::from_yaml(yaml, split, so);
  std::vector<data::Box> boxes;
  for (const data::Sample& s : ds.samples()) boxes.insert(boxes.end(), s.boxes.begin(), s.boxes.end());
  plot_labels(path, boxes, yaml.names);
}

}  // namespace auxft::train
