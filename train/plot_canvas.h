// The drawing kit of the run plots (results.png, the P/R/F1/PR curves, the
// confusion matrix, labels.jpg): axes with "nice" ticks whose labels sit
// outside the frame, polylines (solid or dotted), legends and centred text,
// drawn with OpenCV's Hershey fonts. Images are written atomically.
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace auxft::train::plotting {

inline const cv::Scalar kBlack{0, 0, 0}, kGrey{120, 120, 120}, kLightGrey{225, 225, 225}, kWhite{255, 255, 255};
inline const cv::Scalar kBlue{180, 119, 31};  // matplotlib's C0 (BGR)
inline const cv::Scalar kOrange{14, 127, 255};  // C1
constexpr int kFont = 0;                        // cv::FONT_HERSHEY_SIMPLEX

// Tick positions for [lo, hi]: multiples of 1, 2 or 5 x 10^k, at most max_ticks of them.
std::vector<double> nice_ticks(double lo, double hi, int max_ticks);
// Short tick text: "0.5", "1e-05", "120".
std::string tick_text(double v, double step);

// Matplotlib's tab10 colours, cycled.
cv::Scalar series_color(int i);

struct Axes {
  cv::Rect frame;  // the plotting area in image pixels
  double x0 = 0, x1 = 1, y0 = 0, y1 = 1;
  cv::Point to_px(double x, double y) const;
};

struct AxesStyle {
  std::string title, xlabel, ylabel;
  double font = 0.45;
  int max_xticks = 6, max_yticks = 5;
  bool integer_x = false;  // x ticks at whole numbers only (epochs)
  bool grid = true;
  bool xticks = true;      // false: the caller labels the x axis itself
};

// Draws the frame, ticks, tick labels, axis labels and title inside panel;
// the frame leaves room for the labels so that nothing overprints it.
Axes draw_axes(cv::Mat& img, const cv::Rect& panel, double x0, double x1, double y0, double y1, const AxesStyle& style);

// The data range padded by 5 % (a flat series gets +-0.5 or +-5 %).
void padded_range(const std::vector<double>& v, double& lo, double& hi);

void draw_series(cv::Mat& img, const Axes& ax, const std::vector<double>& xs, const std::vector<double>& ys,
                 const cv::Scalar& color, int thickness, bool dotted = false, bool markers = false);

struct LegendEntry {
  std::string label;
  cv::Scalar color;
  int thickness = 2;
  bool dotted = false;
};
// A boxed legend; anchored at the frame's top right (or top left) corner inside it.
void draw_legend(cv::Mat& img, const Axes& ax, const std::vector<LegendEntry>& entries, double font, bool left = false);
// The same box with its top-left corner at `at`, and its size.
void draw_legend_at(cv::Mat& img, cv::Point at, const std::vector<LegendEntry>& entries, double font);
cv::Size legend_size(const std::vector<LegendEntry>& entries, double font);

// Text centred horizontally on x with its baseline at y.
void put_centered(cv::Mat& img, const std::string& text, int x, int y, double font, const cv::Scalar& color,
                  int thickness = 1);

// Text written bottom-to-top (a y-axis label), centred on (x, y).
void put_vertical(cv::Mat& img, const std::string& text, int x_center, int y_center, double font);

// Encodes by extension (.png or .jpg) and writes atomically; throws naming the path.
void save_image(const std::string& path, const cv::Mat& img);

}  // namespace auxft::train::plotting
