// YOLO label files: one "class cx cy w h" row per object, normalised to
// [0, 1] by the image width and height, 0-based class ids (ecosystem.md
// §1.3). A row with more than 5 values is a polygon "class x1 y1 x2 y2 ...",
// read as the polygon's bounding box, as ultralytics does for segment labels.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace auxft::data {

// One object: class id and normalised centre-xywh.
struct Box {
  int cls = 0;
  float cx = 0, cy = 0, w = 0, h = 0;
  bool operator==(const Box&) const = default;
};

struct LabelOptions {
  // false: the first malformed line throws DataError "file:line: why".
  // true: a malformed line is skipped, counted in LabelStats::bad_lines and
  // reported on stderr (the first `max_warnings` of them).
  bool lenient = false;
  int num_classes = -1;  // > 0: a class id >= num_classes is malformed
  int max_warnings = 20;
  // Bounds on hostile or corrupt files, refused as "file:line: ... (limit N)"
  // in strict and lenient mode alike: they mean the file is not a label file.
  int64_t max_line_bytes = 1 << 20;  // one row (a polygon of ~40000 points)
  int64_t max_rows = 10000;          // non-blank rows in one file
};
// Class ids above this are malformed whatever num_classes is (a model has at
// most this many classes; the id must fit the int it is stored in).
inline constexpr int kMaxClassId = 1 << 20;

struct LabelStats {
  int64_t files = 0;       // label files read
  int64_t missing = 0;     // images without a label file (no boxes)
  int64_t empty = 0;       // label files with no rows
  int64_t boxes = 0;       // boxes kept
  int64_t bad_lines = 0;   // malformed lines skipped (lenient mode)
  int64_t duplicates = 0;  // exact duplicate rows dropped (ultralytics does the same)
  int64_t warnings_printed = 0;
  void merge(const LabelStats& o);
};

// Parses one line; returns false for a blank line. On a malformed line throws
// DataError with message "why" only (the caller adds file:line).
bool parse_label_line(const std::string& line, int num_classes, Box& out);

// Reads a label file. A missing file gives no boxes (stats.missing += 1).
// Coordinates within 1e-6 outside [0, 1] are clamped; further out is an error.
std::vector<Box> read_label_file(const std::string& path, const LabelOptions& opt, LabelStats& stats);

// "cls cx cy w h\n" per box, each value in the shortest form that reads back
// to the same double (Python's str(float) style, as the reference writes).
std::string format_label_line(int cls, double cx, double cy, double w, double h);
std::string format_labels(const std::vector<Box>& boxes);

}  // namespace auxft::data
