#include "train/plot.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>

#include "train/plot_canvas.h"

namespace auxft::train {

std::vector<double> gaussian_smooth(const std::vector<double>& y, double sigma) {
  const int n = static_cast<int>(y.size());
  const int radius = static_cast<int>(4.0 * sigma + 0.5);
  std::vector<double> w(2 * radius + 1);
  double sum = 0;
  for (int k = -radius; k <= radius; ++k) sum += w[k + radius] = std::exp(-0.5 * k * k / (sigma * sigma));
  for (double& v : w) v /= sum;
  auto reflect = [n](int i) {  // 'reflect': d c b a | a b c d | d c b a
    const int period = 2 * n;
    i %= period;
    if (i < 0) i += period;
    return i < n ? i : period - 1 - i;
  };
  std::vector<double> out(y.size(), 0.0);
  for (int i = 0; i < n; ++i)
    for (int k = -radius; k <= radius; ++k) out[i] += w[k + radius] * y[reflect(i + k)];
  return out;
}

std::vector<ResultsPanel> results_panels(const std::vector<std::string>& columns,
                                         const std::vector<std::vector<double>>& rows) {
  std::vector<ResultsPanel> panels;
  size_t lr0 = columns.size();
  for (size_t c = 1; c < columns.size(); ++c) {
    const std::string& name = columns[c];
    if (name == "time") continue;
    if (name.rfind("lr/", 0) == 0) {
      if (lr0 == columns.size()) {
        lr0 = c;
      } else {
        const bool same = std::all_of(rows.begin(), rows.end(), [&](const std::vector<double>& r) {
          return r[c] == r[lr0] || (std::isnan(r[c]) && std::isnan(r[lr0]));
        });
        if (same) {  // one panel for the equal groups: "lr/pg0 = pg1 = pg2"
          for (ResultsPanel& p : panels)
            if (p.column == lr0) p.title += " = " + name.substr(3);
          continue;
        }
      }
    }
    panels.push_back({c, name});
  }
  return panels;
}

void plot_results(const std::string& png_path, const std::vector<std::string>& columns,
                  const std::vector<std::vector<double>>& rows) {
  const std::vector<ResultsPanel> panels = results_panels(columns, rows);
  if (panels.empty()) return;
  const int n = static_cast<int>(panels.size());
  const int cols = std::min(n, 5), grid_rows = (n + cols - 1) / cols;
  const int pw = 360, ph = 270;
  cv::Mat img(grid_rows * ph, cols * pw, CV_8UC3, plotting::kWhite);
  for (int p = 0; p < n; ++p) {
    const size_t c = panels[p].column;
    std::vector<double> xs, ys;
    for (const auto& r : rows)
      if (std::isfinite(r[c])) {
        xs.push_back(r[0]);
        ys.push_back(r[c]);
      }
    double x0 = 0, x1 = 1, y0 = 0, y1 = 1;
    std::vector<double> epochs;
    for (const auto& r : rows) epochs.push_back(r[0]);
    plotting::padded_range(epochs, x0, x1);
    const std::vector<double> smooth = gaussian_smooth(ys, 3.0);
    std::vector<double> both = ys;
    both.insert(both.end(), smooth.begin(), smooth.end());
    plotting::padded_range(both, y0, y1);
    plotting::AxesStyle st;
    st.title = panels[p].title;
    st.font = 0.42;
    st.integer_x = true;
    const cv::Rect panel((p % cols) * pw, (p / cols) * ph, pw, ph);
    const plotting::Axes ax = plotting::draw_axes(img, panel, x0, x1, y0, y1, st);
    if (ys.empty()) {
      plotting::put_centered(img, "not measured", ax.frame.x + ax.frame.width / 2, ax.frame.y + ax.frame.height / 2,
                             0.45, plotting::kGrey);
      continue;
    }
    plotting::draw_series(img, ax, xs, ys, plotting::kBlue, 2, false, true);
    if (ys.size() > 1) plotting::draw_series(img, ax, xs, smooth, plotting::kOrange, 2, true);
    if (p == 0)
      plotting::draw_legend(img, ax, {{"results", plotting::kBlue}, {"smooth", plotting::kOrange, 2, true}}, 0.4);
  }
  plotting::save_image(png_path, img);
}

}  // namespace auxft::train
