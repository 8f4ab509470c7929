// YOLO-format datasets: a data.yaml (`path`, `train`, `val`, `test`, `names`)
// and its images/ + labels/ trees (ecosystem.md §1.2-1.3). The AuXFT
// evaluation yamls add `coarse_names`, `fine_names` and `idmap` (fine id ->
// coarse id, auxft.md §5); those are read too when present.
//
// Contract:
//  - a split entry is a folder (searched recursively for images), a .txt list
//    of image paths (relative ones are relative to the list's folder), a
//    single image, or a YAML list of those;
//  - relative `path` is relative to the yaml's folder; no `path` = that folder;
//  - every malformed label line throws DataError "file:line: why" unless
//    ScanOptions::labels.lenient, which skips and counts it;
//  - an image without a label file is a background image (no boxes);
//  - with verify_images, an unreadable or truncated image is reported and
//    left out of the dataset (listed in corrupt()).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "data/files.h"
#include "data/labels.h"

namespace auxft::data {

// Issue 15 (hostile data): every split source and every entry of a .txt image
// list must lie inside the dataset root (`path:`, lexically: after making it
// absolute and resolving "..", before following symlinks; a symlink inside the
// root pointing elsewhere is followed). Outside it is refused, naming the file
// (and line), unless allow_outside_root (`--allow-outside-root`).
struct DataYamlOptions {
  bool allow_outside_root = false;
};

// true when `p` (absolute, lexically normal) is `root` or below it.
bool is_inside_root(const fs::path& root, const fs::path& p);

struct DataYaml {
  std::string file;   // the yaml itself
  fs::path root;      // resolved `path`
  bool allow_outside_root = false;  // from DataYamlOptions; from_yaml checks list files with it
  std::map<std::string, std::vector<fs::path>> splits;  // "train"/"val"/"test" -> sources
  std::vector<std::string> names;
  // AuXFT evaluation-set extras (empty when absent).
  std::vector<std::string> coarse_names, fine_names;
  // fine -> coarse. load() checks every entry: keys in [0, fine_class_count()),
  // each once; values in [0, coarse_names.size()) (>= 0 without coarse_names).
  std::map<int, int> idmap;

  // Throws DataError naming the file (and line) on a missing or malformed key.
  static DataYaml load(const std::string& path, const DataYamlOptions& opt = {});
  bool has_split(const std::string& split) const;
  const std::vector<fs::path>& split(const std::string& name) const;  // throws if absent
  // The fine classes the idmap keys index: fine_names, else names.
  size_t fine_class_count() const;
  // fine id -> coarse id as a dense vector of fine_class_count() entries (-1 =
  // unmapped). Throws DataError for a key outside it (only possible for a
  // DataYaml not made by load()).
  std::vector<int> idmap_vector() const;
  std::vector<int> valid_coarse() const;  // sorted distinct idmap values
};

struct Sample {
  std::string image;   // path of the image file
  std::string label;   // path of its label file (may not exist)
  std::vector<Box> boxes;
};

struct ScanOptions {
  LabelOptions labels;
  bool verify_images = false;  // check_image_file on every image at scan time
  bool quiet = false;          // no summary line on stderr
  std::string prefix = "data"; // label of the summary line ("train", "val", ...)
  // Non-empty: entries of .txt image lists must be inside it (see DataYamlOptions).
  fs::path root;
};

class YoloDataset {
 public:
  YoloDataset() = default;
  // Images from the given sources, labels found by images/ -> labels/
  // substitution. names may be empty (class ids are then not range-checked).
  static YoloDataset scan(const std::vector<fs::path>& sources, std::vector<std::string> names,
                          const ScanOptions& opt = {});
  static YoloDataset from_yaml(const DataYaml& yaml, const std::string& split, const ScanOptions& opt = {});

  size_t size() const { return samples_.size(); }
  bool empty() const { return samples_.empty(); }
  const Sample& operator[](size_t i) const { return samples_[i]; }
  const std::vector<Sample>& samples() const { return samples_; }
  const std::vector<std::string>& names() const { return names_; }
  const LabelStats& stats() const { return stats_; }
  // Images left out by verify_images, as "path: reason".
  const std::vector<std::string>& corrupt() const { return corrupt_; }

  // Boxes per class id (size = names().size(), or max id + 1 without names).
  std::vector<int64_t> class_counts() const;
  // Maps every box's class through map (e.g. an idmap fine -> coarse) and
  // replaces the names. Throws DataError if a class is outside map.
  void remap_classes(const std::vector<int>& map, std::vector<std::string> new_names);
  // Index of the sample whose image file name equals `name` (with extension,
  // or without when match_stem), -1 if none.
  int64_t find_by_filename(const std::string& name, bool match_stem = false) const;
  // "123 images, 4 backgrounds, 0 corrupt, 456 boxes"
  std::string summary() const;

 private:
  std::vector<Sample> samples_;
  std::vector<std::string> names_;
  LabelStats stats_;
  std::vector<std::string> corrupt_;
  std::map<std::string, int64_t> by_name_, by_stem_;  // built by scan()
  void build_index();
};

}  // namespace auxft::data
