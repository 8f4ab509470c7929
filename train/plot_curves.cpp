#include "train/plot_curves.h"

#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cstdio>

#include "train/plot_canvas.h"

namespace auxft::train {
namespace {

constexpr int kWidth = 1200, kHeight = 800, kPlotWidth = 860;
constexpr size_t kMaxNamedClasses = 20;

std::string class_name(const std::vector<std::string>& names, int64_t cls) {
  return cls >= 0 && cls < static_cast<int64_t>(names.size()) ? names[cls] : "class" + std::to_string(cls);
}

std::vector<double> grid_x() {
  std::vector<double> x(kCurvePoints);
  for (int g = 0; g < kCurvePoints; ++g) x[g] = curve_x(g);
  return x;
}

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, f, v);
  return buf;
}

// One curve figure: the per-class lines, the thick mean line, the legend to the right.
void curve_figure(const std::filesystem::path& path, const std::string& title, const std::string& xlabel,
                  const std::string& ylabel, const std::vector<std::vector<double>>& per_class,
                  const std::vector<std::string>& class_labels, const std::vector<double>& mean,
                  const std::string& mean_label) {
  cv::Mat img(kHeight, kWidth, CV_8UC3, plotting::kWhite);
  plotting::AxesStyle st;
  st.title = title;
  st.xlabel = xlabel;
  st.ylabel = ylabel;
  st.font = 0.6;
  st.max_xticks = st.max_yticks = 6;
  const plotting::Axes ax = plotting::draw_axes(img, {0, 0, kPlotWidth, kHeight}, 0, 1, 0, 1, st);
  const std::vector<double> x = grid_x();
  std::vector<plotting::LegendEntry> legend;
  const bool named = per_class.size() <= kMaxNamedClasses;
  for (size_t i = 0; i < per_class.size(); ++i) {
    const cv::Scalar color = named ? plotting::series_color(static_cast<int>(i) + 1) : plotting::kGrey;
    plotting::draw_series(img, ax, x, per_class[i], color, 1);
    if (named) legend.push_back({class_labels[i], color, 1});
  }
  plotting::draw_series(img, ax, x, mean, plotting::kBlue, 3);
  legend.insert(legend.begin(), {mean_label, plotting::kBlue, 3});
  plotting::draw_legend_at(img, {ax.frame.x + ax.frame.width + 16, ax.frame.y}, legend, 0.5);
  plotting::save_image(path.string(), img);
}

}  // namespace

MeanCurve mean_confidence_curve(const std::vector<std::vector<double>>& per_class) {
  MeanCurve m;
  std::vector<double> mean(kCurvePoints, 0.0);
  for (const auto& c : per_class)
    for (int g = 0; g < kCurvePoints; ++g) mean[g] += c[g] / static_cast<double>(per_class.size());
  m.y = smooth_box(mean, 0.05);
  const auto best = std::max_element(m.y.begin(), m.y.end());
  m.best = *best;
  m.at = curve_x(static_cast<int>(best - m.y.begin()));
  return m;
}

void plot_curves(const std::filesystem::path& dir, const ApResult& r, const std::vector<std::string>& names) {
  const size_t nc = r.classes.size();
  if (nc == 0) return;
  std::vector<std::string> ap_labels, labels;
  for (size_t i = 0; i < nc; ++i) {
    labels.push_back(class_name(names, r.classes[i]));
    ap_labels.push_back(labels.back() + " " + fmt("%.3f", r.ap[i][0]));
  }
  std::vector<double> pr_mean(kCurvePoints, 0.0);
  for (const auto& c : r.pr_curve)
    for (int g = 0; g < kCurvePoints; ++g) pr_mean[g] += c[g] / static_cast<double>(nc);
  curve_figure(dir / "PR_curve.png", "Precision-Recall Curve", "Recall", "Precision", r.pr_curve, ap_labels, pr_mean,
               "all classes " + fmt("%.3f", r.map50) + " mAP@0.5");
  struct Which { const char* file; const char* name; const std::vector<std::vector<double>>* curves; };
  for (const Which& w : {Which{"F1_curve.png", "F1", &r.f1_curve}, Which{"P_curve.png", "Precision", &r.p_curve},
                         Which{"R_curve.png", "Recall", &r.r_curve}}) {
    const MeanCurve m = mean_confidence_curve(*w.curves);
    curve_figure(dir / w.file, std::string(w.name) + "-Confidence Curve", "Confidence", w.name, *w.curves, labels, m.y,
                 "all classes " + fmt("%.2f", m.best) + " at " + fmt("%.3f", m.at));
  }
}

}  // namespace auxft::train
