// What a validation reports, as ultralytics' `yolo val` prints and saves it:
// the table (Class, Images, Instances, Box(P, R, mAP50, mAP50-95), the "all"
// row and one row per class with labels), and metrics.json / metrics.csv
// (the same numbers, shortest round-trip decimals).
#pragma once

#include <cstdio>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "train/metrics.h"
#include "train/validator.h"

namespace auxft::train {

struct ValRow {
  std::string name;  // "all" or the class name
  int64_t cls = -1;  // -1 for "all"
  int64_t images = 0, instances = 0;
  double precision = 0, recall = 0, map50 = 0, map50_95 = 0;
};

// Row 0 is "all"; then one per class of r.classes (those with labels).
std::vector<ValRow> val_rows(const ApResult& r, const Validator& v);

// ultralytics' format: '%22s' '%11i' x 2 '%11.3g' x 4; per_class adds the class rows.
void print_val_table(std::FILE* out, const std::vector<ValRow>& rows, bool per_class);

// metrics.json ({"all": {...}, "classes": [...], plus `extra` as numbers}) and metrics.csv.
void write_val_metrics(const std::filesystem::path& dir, const std::vector<ValRow>& rows,
                       const std::map<std::string, double>& extra);

// Shortest decimal that reads back as v (std::to_chars); "nan" for NaN.
std::string shortest(double v);

}  // namespace auxft::train
