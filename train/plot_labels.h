// labels.jpg as ultralytics' plot_labels: the instances per class (bar
// chart), up to 1000 box outlines centred on one square (their shapes), and
// 2-D histograms of the box centres (x, y) and sizes (width, height), all in
// normalised image units.
#pragma once

#include <string>
#include <vector>

#include "data/labels.h"
#include "data/yolo_dataset.h"

namespace auxft::train {

void plot_labels(const std::string& path, const std::vector<data::Box>& boxes, const std::vector<std::string>& names);

// labels.jpg of a data.yaml's split (scanned quietly again: the trainer's
// loader does not keep the labels), the yaml read with the trainer's options.
void plot_split_labels(const std::string& path, const std::string& data_yaml, const std::string& split,
                       const data::DataYamlOptions& yaml_opt = {});

// Counts of (a, b) pairs in [0, 1]^2 on a bins x bins grid (row = b, column = a;
// values outside are clamped into the edge bins).
std::vector<int64_t> histogram_2d(const std::vector<double>& a, const std::vector<double>& b, int bins);

}  // namespace auxft::train
