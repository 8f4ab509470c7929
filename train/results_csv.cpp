#include "train/results_csv.h"

#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "util/atomic_file.h"

namespace auxft::train {

namespace fs = std::filesystem;

std::string format_g6(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.6g", v);
  return buf;
}

ResultsCsv::ResultsCsv(fs::path path, std::vector<std::string> columns)
    : path_(std::move(path)), columns_(std::move(columns)) {}

void ResultsCsv::load_existing() {
  rows_.clear();
  std::ifstream f(path_);
  if (!f) return;
  std::string line;
  int64_t lineno = 0;
  while (std::getline(f, line)) {
    ++lineno;
    if (lineno == 1 || line.empty()) continue;  // header
    std::vector<double> row;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) {
      try {
        row.push_back(std::stod(cell));
      } catch (const std::exception&) {
        throw std::runtime_error(path_.string() + ":" + std::to_string(lineno) + ": not a number: '" + cell + "'");
      }
    }
    if (row.size() != columns_.size())
      throw std::runtime_error(path_.string() + ":" + std::to_string(lineno) + ": " + std::to_string(row.size()) +
                               " values, expected " + std::to_string(columns_.size()));
    rows_.push_back(row);
  }
}

void ResultsCsv::truncate_after_epoch(double epoch) {
  std::vector<std::vector<double>> kept;
  for (auto& r : rows_)
    if (r[0] <= epoch) kept.push_back(r);
  rows_ = kept;
}

void ResultsCsv::append(const std::vector<double>& row) {
  if (row.size() != columns_.size())
    throw std::invalid_argument("results.csv: row of " + std::to_string(row.size()) + " values for " +
                                std::to_string(columns_.size()) + " columns");
  rows_.push_back(row);
  std::string text;
  for (size_t i = 0; i < columns_.size(); ++i) text += (i ? "," : "") + columns_[i];
  text += "\n";
  for (auto& r : rows_) {
    for (size_t i = 0; i < r.size(); ++i) text += (i ? "," : "") + format_g6(r[i]);
    text += "\n";
  }
  util::write_file_atomic(path_, text);
}

}  // namespace auxft::train
