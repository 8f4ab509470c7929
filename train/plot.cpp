#include "train/plot.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "train/results_csv.h"
#include "util/atomic_file.h"

namespace auxft::train {

void plot_results(const std::string& png_path, const std::vector<std::string>& columns,
                  const std::vector<std::vector<double>>& rows) {
  const int panels = static_cast<int>(columns.size()) - 1;  // column 0 is the epoch
  if (panels <= 0) return;
  const int cols = std::min(panels, 5), grid_rows = (panels + cols - 1) / cols;
  const int pw = 300, ph = 220;
  cv::Mat img(grid_rows * ph, cols * pw, CV_8UC3, cv::Scalar(255, 255, 255));
  for (int p = 0; p < panels; ++p) {
    const int ox = (p % cols) * pw, oy = (p / cols) * ph;
    const int left = ox + 45, right = ox + pw - 10, top = oy + 28, bottom = oy + ph - 25;
    cv::putText(img, columns[p + 1], {ox + 8, oy + 18}, cv::FONT_HERSHEY_SIMPLEX, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
    cv::rectangle(img, {left, top}, {right, bottom}, {180, 180, 180});
    std::vector<double> xs, ys;
    for (const auto& r : rows)
      if (std::isfinite(r[p + 1])) {
        xs.push_back(r[0]);
        ys.push_back(r[p + 1]);
      }
    if (ys.empty()) continue;
    double x0 = *std::min_element(xs.begin(), xs.end()), x1 = *std::max_element(xs.begin(), xs.end());
    double y0 = *std::min_element(ys.begin(), ys.end()), y1 = *std::max_element(ys.begin(), ys.end());
    if (x1 == x0) x1 = x0 + 1;
    if (y1 == y0) { y0 -= 0.5; y1 += 0.5; }
    auto to_px = [&](double x, double y) {
      return cv::Point(left + static_cast<int>((x - x0) / (x1 - x0) * (right - left)),
                       bottom - static_cast<int>((y - y0) / (y1 - y0) * (bottom - top)));
    };
    cv::putText(img, format_g6(y1), {ox + 2, top + 10}, cv::FONT_HERSHEY_SIMPLEX, 0.3, {80, 80, 80}, 1, cv::LINE_AA);
    cv::putText(img, format_g6(y0), {ox + 2, bottom}, cv::FONT_HERSHEY_SIMPLEX, 0.3, {80, 80, 80}, 1, cv::LINE_AA);
    for (size_t i = 1; i < xs.size(); ++i)
      cv::line(img, to_px(xs[i - 1], ys[i - 1]), to_px(xs[i], ys[i]), {200, 100, 30}, 2, cv::LINE_AA);
    for (size_t i = 0; i < xs.size(); ++i) cv::circle(img, to_px(xs[i], ys[i]), 3, {200, 100, 30}, -1, cv::LINE_AA);
  }
  // Encoded in memory, so the temp file has the standard "<path>.tmp.<pid>"
  // name that remove_stale_temp_files recognises after a kill.
  std::vector<uchar> png;
  if (!cv::imencode(".png", img, png)) throw std::runtime_error("cannot encode " + png_path);
  util::write_file_atomic(png_path, std::string_view(reinterpret_cast<const char*>(png.data()), png.size()));
}

}  // namespace auxft::train
