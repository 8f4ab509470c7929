// confusion_matrix.png and confusion_matrix_normalized.png as ultralytics'
// ConfusionMatrix.plot: a heat map (Blues) with the predicted class down and
// the true class across, names + "background" as tick labels, counts (or the
// column-normalised fractions) written in the cells for fewer than 30 classes;
// cells below 0.005 are left blank as ultralytics leaves them.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "train/confusion_matrix.h"

namespace auxft::train {

void plot_confusion_matrix(const std::filesystem::path& png, const ConfusionMatrix& m,
                           const std::vector<std::string>& names, bool normalize);

}  // namespace auxft::train
