// results.png: one panel per results.csv column (but epoch and time), as
// ultralytics' plot_results draws them: the values with dot markers and a
// dotted "smooth" curve (gaussian_filter1d, sigma 3), x ticks at epochs, y
// tick labels outside the frame. lr/pg1 and lr/pg2 get a panel only when they
// differ from lr/pg0 (in the reference's schedule they are equal after warm-up).
#pragma once

#include <string>
#include <vector>

namespace auxft::train {

void plot_results(const std::string& png_path, const std::vector<std::string>& columns,
                  const std::vector<std::vector<double>>& rows);

// scipy.ndimage.gaussian_filter1d(y, sigma) with its defaults (truncate 4,
// mode 'reflect').
std::vector<double> gaussian_smooth(const std::vector<double>& y, double sigma);

// The columns results.png draws (indices into columns), and each panel's title.
struct ResultsPanel {
  size_t column;
  std::string title;
};
std::vector<ResultsPanel> results_panels(const std::vector<std::string>& columns,
                                         const std::vector<std::vector<double>>& rows);

}  // namespace auxft::train
