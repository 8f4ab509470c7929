#include "train/plot_confusion.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "train/plot_canvas.h"
#include "util/printable.h"

namespace auxft::train {
namespace {

// matplotlib's "Blues" between its ends (BGR): 0 -> near white, 1 -> dark blue.
cv::Scalar blues(double t) {
  t = std::clamp(t, 0.0, 1.0);
  const double lo[3] = {255, 251, 247}, mid[3] = {225, 158, 107}, hi[3] = {107, 48, 8};
  cv::Scalar c;
  for (int k = 0; k < 3; ++k)
    c[k] = t < 0.5 ? lo[k] + (mid[k] - lo[k]) * t * 2 : mid[k] + (hi[k] - mid[k]) * (t - 0.5) * 2;
  return c;
}

std::string cell_text(double v, bool normalize) {
  char buf[32];
  std::snprintf(buf, sizeof buf, normalize ? "%.2f" : "%.0f", v);
  return buf;
}

}  // namespace

void plot_confusion_matrix(const std::filesystem::path& png, const ConfusionMatrix& m,
                           const std::vector<std::string>& names, bool normalize) {
  const int n = static_cast<int>(m.nc()) + 1;
  std::vector<std::string> ticks;
  for (int i = 0; i + 1 < n; ++i)
    ticks.push_back(i < static_cast<int>(names.size()) ? util::printable(names[i]) : "class" + std::to_string(i));
  ticks.push_back("background");
  const double font = n <= 30 ? 0.5 : 0.35;
  int base = 0, label_w = 0;
  for (const std::string& t : ticks) label_w = std::max(label_w, cv::getTextSize(t, plotting::kFont, font, 1, &base).width);
  const int cell = std::clamp(760 / n, 8, 96);
  const int left = 50 + label_w + 10, top = 60, right_bar = 110;
  const int bottom = 50 + label_w + 10;
  cv::Mat img(top + n * cell + bottom, left + n * cell + right_bar, CV_8UC3, plotting::kWhite);
  double vmax = 0;
  std::vector<double> v(static_cast<size_t>(n * n));
  for (int p = 0; p < n; ++p)
    for (int t = 0; t < n; ++t) {
      v[p * n + t] = normalize ? m.normalized(p, t) : static_cast<double>(m.count(p, t));
      vmax = std::max(vmax, v[p * n + t]);
    }
  if (vmax <= 0) vmax = 1;
  for (int p = 0; p < n; ++p)
    for (int t = 0; t < n; ++t) {
      const double x = v[p * n + t];
      const cv::Rect r(left + t * cell, top + p * cell, cell, cell);
      if (x < 0.005) continue;  // blank, as ultralytics' NaN cells
      cv::rectangle(img, r, blues(x / vmax), cv::FILLED);
      if (n < 30) {
        const cv::Scalar ink = x / vmax > 0.5 ? plotting::kWhite : plotting::kBlack;
        const double cf = std::min(font, cell / 80.0);
        plotting::put_centered(img, cell_text(x, normalize), r.x + cell / 2, r.y + cell / 2 + static_cast<int>(6 * cf / 0.5), cf, ink);
      }
    }
  cv::rectangle(img, {left, top, n * cell, n * cell}, plotting::kGrey, 1);
  for (int i = 0; i < n; ++i) {
    const int th = cv::getTextSize(ticks[i], plotting::kFont, font, 1, &base).height;
    const int tw = cv::getTextSize(ticks[i], plotting::kFont, font, 1, &base).width;
    cv::putText(img, ticks[i], {left - 8 - tw, top + i * cell + cell / 2 + th / 2}, plotting::kFont, font,
                plotting::kBlack, 1, cv::LINE_AA);
    plotting::put_vertical(img, ticks[i], left + i * cell + cell / 2, top + n * cell + 8 + tw / 2, font);
  }
  plotting::put_centered(img, normalize ? "Confusion Matrix Normalized" : "Confusion Matrix", left + n * cell / 2, 36,
                         0.75, plotting::kBlack);
  plotting::put_centered(img, "True", left + n * cell / 2, img.rows - 16, 0.6, plotting::kBlack);
  plotting::put_vertical(img, "Predicted", 20, top + n * cell / 2, 0.6);
  // Colour bar with its ends labelled.
  const int bx = left + n * cell + 24, bh = n * cell;
  for (int y = 0; y < bh; ++y) cv::line(img, {bx, top + y}, {bx + 20, top + y}, blues(1.0 - y / double(bh)), 1);
  cv::rectangle(img, {bx, top, 20, bh}, plotting::kGrey, 1);
  cv::putText(img, cell_text(vmax, normalize), {bx + 26, top + 10}, plotting::kFont, 0.45, plotting::kBlack, 1, cv::LINE_AA);
  cv::putText(img, "0", {bx + 26, top + bh}, plotting::kFont, 0.45, plotting::kBlack, 1, cv::LINE_AA);
  plotting::save_image(png.string(), img);
}

}  // namespace auxft::train
