// The ultralytics run-directory conventions (ecosystem.md §1.4-1.5):
// runs/<task>/<name> incremented to name2, name3, ... unless exist_ok;
// results.csv with one row per epoch (header once, values as %.6g), each
// write atomic (temp file + rename) so an interrupted run never leaves a
// truncated file.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "util/atomic_file.h"
#include "util/run_dir.h"

namespace auxft::train {

// "runs/train/exp" -> itself if absent (or exist_ok), else the first free
// "runs/train/exp2", "exp3", ... (util/run_dir.h).
using util::increment_run_dir;

// Writes through a temp file + rename (util/atomic_file.h); throws on failure.
using util::write_file_atomic;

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
