// The validation curves as ultralytics draws them (ap_per_class(plot=True)):
//   PR_curve.png  precision over recall at IoU 0.5, per class ("name 0.912",
//                 AP50) and their mean ("all classes 0.870 mAP@0.5");
//   F1_curve.png, P_curve.png, R_curve.png  the metric over confidence, per
//                 class and the mean smoothed by a 51-tap box filter
//                 ("all classes 0.85 at 0.412": its maximum and where).
// Per-class lines are drawn (and named in the legend) for fewer than 21 classes.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "train/metrics.h"

namespace auxft::train {

// What the "all classes" line of a confidence curve is: the mean over the
// classes, smoothed (fraction 0.05), and its maximum and where it is.
struct MeanCurve {
  std::vector<double> y;
  double best = 0, at = 0;
};
MeanCurve mean_confidence_curve(const std::vector<std::vector<double>>& per_class);

// Writes PR_curve.png, F1_curve.png, P_curve.png and R_curve.png into dir.
// names[i] names r.classes[i]'s class id (class<id> when out of range).
void plot_curves(const std::filesystem::path& dir, const ApResult& r, const std::vector<std::string>& names);

}  // namespace auxft::train
