#include "train/plot_canvas.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "util/atomic_file.h"

namespace auxft::train::plotting {

std::vector<double> nice_ticks(double lo, double hi, int max_ticks) {
  if (!(hi > lo) || max_ticks < 2) return {lo};
  const double raw = (hi - lo) / (max_ticks - 1);
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = 10 * mag;
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (m * mag >= raw) {
      step = m * mag;
      break;
    }
  std::vector<double> ticks;
  if (!std::isfinite(step) || step <= 0) return {lo};
  const double first = std::ceil(lo / step - 1e-9);
  for (int k = 0; k <= 2 * max_ticks; ++k) {  // bounded: at most max_ticks + 1 fit
    const double t = (first + k) * step;
    if (t > hi + step * 1e-9) break;
    ticks.push_back(std::abs(t) < step * 1e-9 ? 0.0 : t);
  }
  return ticks;
}

std::string tick_text(double v, double step) {
  char buf[32];
  const double a = std::max(std::abs(v), std::abs(step));
  if (v != 0 && (a < 1e-3 || a >= 1e5)) {
    std::snprintf(buf, sizeof buf, "%.1e", v);
  } else {
    const int decimals = std::clamp(static_cast<int>(std::ceil(-std::log10(step) - 1e-9)), 0, 6);
    std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  }
  return buf;
}

cv::Scalar series_color(int i) {
  static const cv::Scalar tab10[] = {{180, 119, 31}, {14, 127, 255}, {44, 160, 44},   {40, 39, 214},
                                     {189, 103, 148}, {75, 86, 140},  {194, 119, 227}, {127, 127, 127},
                                     {34, 189, 188},  {207, 190, 23}};
  return tab10[((i % 10) + 10) % 10];
}

cv::Point Axes::to_px(double x, double y) const {
  const double fx = x1 == x0 ? 0.5 : (x - x0) / (x1 - x0), fy = y1 == y0 ? 0.5 : (y - y0) / (y1 - y0);
  return {frame.x + static_cast<int>(std::lround(fx * frame.width)),
          frame.y + frame.height - static_cast<int>(std::lround(fy * frame.height))};
}

void put_centered(cv::Mat& img, const std::string& text, int x, int y, double font, const cv::Scalar& color,
                  int thickness) {
  int base = 0;
  const cv::Size ts = cv::getTextSize(text, kFont, font, thickness, &base);
  cv::putText(img, text, {x - ts.width / 2, y}, kFont, font, color, thickness, cv::LINE_AA);
}

namespace {

int text_width(const std::string& text, double font) {
  int base = 0;
  return cv::getTextSize(text, kFont, font, 1, &base).width;
}

int text_height(double font) {
  int base = 0;
  return cv::getTextSize("0", kFont, font, 1, &base).height;
}

}  // namespace

void put_vertical(cv::Mat& img, const std::string& text, int x_center, int y_center, double font) {
  int base = 0;
  const cv::Size ts = cv::getTextSize(text, kFont, font, 1, &base);
  cv::Mat strip(ts.height + base + 4, ts.width + 4, img.type(), kWhite);
  cv::putText(strip, text, {2, ts.height + 1}, kFont, font, kBlack, 1, cv::LINE_AA);
  cv::Mat rotated;
  cv::rotate(strip, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
  cv::Rect dst(x_center - rotated.cols / 2, y_center - rotated.rows / 2, rotated.cols, rotated.rows);
  dst &= cv::Rect(0, 0, img.cols, img.rows);
  if (dst.area() > 0) rotated(cv::Rect(0, 0, dst.width, dst.height)).copyTo(img(dst));
}

Axes draw_axes(cv::Mat& img, const cv::Rect& panel, double x0, double x1, double y0, double y1, const AxesStyle& st) {
  Axes ax;
  ax.x0 = x0, ax.x1 = x1, ax.y0 = y0, ax.y1 = y1;
  std::vector<double> yt = nice_ticks(y0, y1, st.max_yticks);
  std::vector<double> xt = nice_ticks(x0, x1, st.max_xticks);
  if (!st.xticks) {
    xt.clear();
  } else if (st.integer_x) {
    const double a = std::ceil(x0), b = std::floor(x1);
    xt = b > a ? nice_ticks(a, b, st.max_xticks) : std::vector<double>{a};
    xt.erase(std::remove_if(xt.begin(), xt.end(), [](double v) { return v != std::round(v); }), xt.end());
  }
  const double ystep = yt.size() > 1 ? yt[1] - yt[0] : std::max(std::abs(y1 - y0), 1e-12);
  const double xstep = xt.size() > 1 ? xt[1] - xt[0] : 1.0;
  int label_w = 0;
  for (double v : yt) label_w = std::max(label_w, text_width(tick_text(v, ystep), st.font));
  const int th = text_height(st.font);
  const int left = panel.x + 8 + label_w + (st.ylabel.empty() ? 0 : th + 10);
  const int top = panel.y + (st.title.empty() ? 10 : 2 * th + 12);
  const int bottom = panel.y + panel.height - (2 * th + 12) - (st.xlabel.empty() ? 0 : th + 8);
  const int right = panel.x + panel.width - 14;
  ax.frame = cv::Rect(left, top, std::max(right - left, 10), std::max(bottom - top, 10));
  if (st.grid) {
    for (double v : yt) {
      const int y = ax.to_px(x0, v).y;
      cv::line(img, {ax.frame.x, y}, {ax.frame.x + ax.frame.width, y}, kLightGrey, 1);
    }
    for (double v : xt) {
      const int x = ax.to_px(v, y0).x;
      cv::line(img, {x, ax.frame.y}, {x, ax.frame.y + ax.frame.height}, kLightGrey, 1);
    }
  }
  cv::rectangle(img, ax.frame, kGrey, 1);
  for (double v : yt) {
    const cv::Point p = ax.to_px(x0, v);
    const std::string t = tick_text(v, ystep);
    cv::line(img, {ax.frame.x - 4, p.y}, {ax.frame.x, p.y}, kGrey, 1);
    cv::putText(img, t, {ax.frame.x - 6 - text_width(t, st.font), p.y + th / 2}, kFont, st.font, kBlack, 1, cv::LINE_AA);
  }
  for (double v : xt) {
    const cv::Point p = ax.to_px(v, y0);
    cv::line(img, {p.x, ax.frame.y + ax.frame.height}, {p.x, ax.frame.y + ax.frame.height + 4}, kGrey, 1);
    put_centered(img, tick_text(v, xstep), p.x, ax.frame.y + ax.frame.height + 8 + th, st.font, kBlack);
  }
  if (!st.title.empty()) put_centered(img, st.title, ax.frame.x + ax.frame.width / 2, panel.y + th + 6, st.font * 1.15, kBlack);
  if (!st.xlabel.empty())
    put_centered(img, st.xlabel, ax.frame.x + ax.frame.width / 2, ax.frame.y + ax.frame.height + 2 * th + 20, st.font,
                 kBlack);
  if (!st.ylabel.empty()) put_vertical(img, st.ylabel, panel.x + 4 + th / 2, ax.frame.y + ax.frame.height / 2, st.font);
  return ax;
}

void padded_range(const std::vector<double>& v, double& lo, double& hi) {
  lo = 0, hi = 1;
  bool any = false;
  for (double x : v)
    if (std::isfinite(x)) {
      lo = any ? std::min(lo, x) : x;
      hi = any ? std::max(hi, x) : x;
      any = true;
    }
  if (!any) return lo = 0, hi = 1, void();
  if (hi == lo) {
    const double d = lo == 0 ? 0.5 : std::abs(lo) * 0.05;
    lo -= d, hi += d;
    return;
  }
  const double pad = 0.05 * (hi - lo);
  lo -= pad, hi += pad;
}

void draw_series(cv::Mat& img, const Axes& ax, const std::vector<double>& xs, const std::vector<double>& ys,
                 const cv::Scalar& color, int thickness, bool dotted, bool markers) {
  // One pixel past the frame, so that a curve on y = y0 or x = x1 is drawn whole.
  const cv::Rect clip = cv::Rect(ax.frame.x, ax.frame.y, ax.frame.width + 1, ax.frame.height + 1) &
                        cv::Rect(0, 0, img.cols, img.rows);
  cv::Mat roi = img(clip);
  const cv::Point off(clip.x, clip.y);
  double dash = 0;  // distance along the line, for the dotted pattern (4 on, 4 off)
  for (size_t i = 1; i < xs.size() && i < ys.size(); ++i) {
    if (!std::isfinite(ys[i - 1]) || !std::isfinite(ys[i])) continue;
    const cv::Point a = ax.to_px(xs[i - 1], ys[i - 1]) - off, b = ax.to_px(xs[i], ys[i]) - off;
    if (!dotted) {
      cv::line(roi, a, b, color, thickness, cv::LINE_AA);
      continue;
    }
    const double len = std::hypot(b.x - a.x, b.y - a.y);
    for (double t = 0; t < len; t += 1.0, dash += 1.0)
      if (std::fmod(dash, 8.0) < 4.0) {
        const double f0 = t / len, f1 = std::min(t + 1.0, len) / len;
        cv::line(roi, a + (b - a) * f0, a + (b - a) * f1, color, thickness, cv::LINE_AA);
      }
  }
  if (markers)
    for (size_t i = 0; i < xs.size() && i < ys.size(); ++i)
      if (std::isfinite(ys[i])) cv::circle(roi, ax.to_px(xs[i], ys[i]) - off, thickness + 1, color, -1, cv::LINE_AA);
}

cv::Size legend_size(const std::vector<LegendEntry>& entries, double font) {
  int w = 0;
  for (const LegendEntry& e : entries) w = std::max(w, text_width(e.label, font));
  return {w + 26 + 18, static_cast<int>(entries.size()) * (text_height(font) + 8) + 6};
}

void draw_legend_at(cv::Mat& img, cv::Point at, const std::vector<LegendEntry>& entries, double font) {
  if (entries.empty()) return;
  const int th = text_height(font), row = th + 8, swatch = 26;
  const cv::Size size = legend_size(entries, font);
  cv::Rect box(at, size);
  box &= cv::Rect(0, 0, img.cols, img.rows);
  if (box.area() == 0) return;
  cv::Mat region = img(box);
  cv::Mat white(region.size(), region.type(), kWhite);
  cv::addWeighted(region, 0.2, white, 0.8, 0, region);
  cv::rectangle(img, box, kLightGrey, 1);
  for (size_t i = 0; i < entries.size(); ++i) {
    const int cy = at.y + 4 + static_cast<int>(i) * row + row / 2;
    const LegendEntry& e = entries[i];
    if (e.dotted) {
      for (int s = 0; s < swatch; s += 8)
        cv::line(img, {at.x + 6 + s, cy}, {at.x + 6 + std::min(s + 4, swatch), cy}, e.color, e.thickness);
    } else {
      cv::line(img, {at.x + 6, cy}, {at.x + 6 + swatch, cy}, e.color, e.thickness, cv::LINE_AA);
    }
    cv::putText(img, e.label, {at.x + swatch + 12, cy + th / 2}, kFont, font, kBlack, 1, cv::LINE_AA);
  }
}

void draw_legend(cv::Mat& img, const Axes& ax, const std::vector<LegendEntry>& entries, double font, bool left) {
  const cv::Size size = legend_size(entries, font);
  const int x = left ? ax.frame.x + 8 : ax.frame.x + ax.frame.width - size.width - 8;
  draw_legend_at(img, {x, ax.frame.y + 8}, entries, font);
}

void save_image(const std::string& path, const cv::Mat& img) {
  const bool jpg = path.size() >= 4 && (path.compare(path.size() - 4, 4, ".jpg") == 0 || path.compare(path.size() - 4, 4, "jpeg") == 0);
  std::vector<uchar> bytes;
  const std::vector<int> params = jpg ? std::vector<int>{cv::IMWRITE_JPEG_QUALITY, 92} : std::vector<int>{};
  if (!cv::imencode(jpg ? ".jpg" : ".png", img, bytes, params)) throw std::runtime_error("cannot encode " + path);
  // In memory first, so the temp file has the "<path>.tmp.<pid>" name that
  // remove_stale_temp_files recognises after a kill.
  util::write_file_atomic(path, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

}  // namespace auxft::train::plotting
