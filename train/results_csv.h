// results.csv of a training run (ecosystem.md §1.5): one row per epoch, the
// header once, values as Python's '%.6g'; every write rewrites the whole file
// atomically (util/atomic_file.h), so an interrupted run never leaves a
// truncated file. The run folder itself is util/run_dir.h.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace auxft::train {

class ResultsCsv {
 public:
  ResultsCsv(std::filesystem::path path, std::vector<std::string> columns);
  // Reads back existing rows (for --resume); throws naming the file and line on a malformed row.
  void load_existing();
  void append(const std::vector<double>& row);  // rewrites the whole file atomically
  const std::vector<std::string>& columns() const { return columns_; }
  const std::vector<std::vector<double>>& rows() const { return rows_; }
  // Keeps only rows whose first column (epoch) is <= epoch (resume after a crash mid-epoch).
  void truncate_after_epoch(double epoch);

 private:
  std::filesystem::path path_;
  std::vector<std::string> columns_;
  std::vector<std::vector<double>> rows_;
};

// Python '%.6g'.
std::string format_g6(double v);

}  // namespace auxft::train
