// results.png: one small line plot per results.csv column (but epoch), as
// ultralytics' plot_results draws them. OpenCV drawing, no fonts beyond Hershey.
#pragma once

#include <string>
#include <vector>

namespace auxft::train {

void plot_results(const std::string& png_path, const std::vector<std::string>& columns,
                  const std::vector<std::vector<double>>& rows);

}  // namespace auxft::train
