// `auxft data openimages`: OpenImages (v6/v7 box annotations) -> the AuXFT
// 31-class YOLO dataset, doing what the reference's OI_subset.py does plus
// the manual rearrangement its README asks for (auxft.md §3, ecosystem.md §3):
//  - drop every box row with IsDepiction == 1 (0 and -1 are kept; no other
//    flag is used);
//  - keep the rows whose LabelName is the MID of one of the remap table's
//    display names (exact DisplayName match in the class-descriptions CSV),
//    with the table's target id;
//  - per image: one "id cx cy w h" line per kept box, cx = XMin + w/2,
//    w = XMax - XMin (same for y), values in Python str(float) form; exact
//    duplicate lines are dropped (ultralytics drops them when loading; found
//    with a hash set per image, so one image with 100k boxes stays linear);
//  - out/<split>/images/<ImageID>.jpg (hard link, else copy) and
//    out/<split>/labels/<ImageID>.txt, split names train, val, test;
//    out/data.yaml with the 31 names (emitted by yaml-cpp, so any folder or
//    class name reads back as itself).
// The annotation CSV is streamed (the train file is ~2.3 GB). A malformed row
// is an error naming file:line, or with `lenient` a warning, skipped and
// counted. A missing image is counted, listed in out/<split>/missing_images.txt
// and skipped; so is a truncated or undecodable one (corrupt_images.txt).
// The output folder is marked as ours by a manifest (datasets/openimages_output.h):
// a re-run with the same inputs resumes and ends exactly as a fresh import
// (a complete one rewrites nothing); other inputs are refused unless
// `replace`; a non-empty folder we did not make is refused. Every write is
// temp file + rename.
//
// Inputs found under src (first match wins):
//  - class descriptions: oidv6-class-descriptions.csv, oidv7-class-descriptions.csv,
//    class-descriptions-boxable.csv, oidv7-class-descriptions-boxable.csv,
//    class-descriptions.csv, metadata/classes.csv (a LabelName,DisplayName
//    header row is detected and skipped);
//  - annotations: oidv6-train-annotations-bbox.csv or train-annotations-bbox.csv,
//    validation-annotations-bbox.csv, test-annotations-bbox.csv, each also
//    under annotations/, or FiftyOne's <split>/labels/detections.csv;
//  - images: <split>/<ImageID>.jpg, the CVDF shards <split>_<h>/<ImageID>.jpg
//    (h = first hex digit of the id), or FiftyOne's <split>/data/<ImageID>.jpg.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "data/files.h"

namespace auxft::datasets {

struct OpenImagesOptions {
  std::string src;                // OpenImages root
  std::string out;                // output dataset folder
  std::vector<std::string> splits = {"train", "validation", "test"};
  bool splits_given = false;      // false: splits without an annotation CSV are skipped quietly
  std::string remap;              // remap table; empty = find_table(kRemapTableName)
  std::string classes;            // class-descriptions CSV; empty = search src
  data::PlaceMode place = data::PlaceMode::kAuto;
  bool lenient = false;           // bad rows: warn + count instead of an error
  bool replace = false;           // out holds an import of other inputs: delete its files, import afresh
  int max_warnings = 20;
  bool quiet = false;             // no progress bars or summary on stderr
};

struct OpenImagesSplitReport {
  std::string split;              // OpenImages name: train / validation / test
  std::string out_split;          // output name: train / val / test
  std::string csv;                // annotation file read
  int64_t rows = 0;               // data rows in the CSV
  int64_t depiction_dropped = 0;  // target-class rows with IsDepiction == 1
  int64_t bad_rows = 0;           // malformed rows skipped (lenient)
  int64_t duplicate_boxes = 0;    // exact duplicate label lines dropped
  int64_t boxes = 0;              // boxes written (images present only)
  int64_t images = 0;             // images with at least one kept box, present on disk
  int64_t missing_images = 0;
  std::vector<std::string> missing;  // their ImageIDs (also written to missing_images.txt)
  int64_t corrupt_images = 0;        // truncated/undecodable source images, skipped
  std::vector<std::string> corrupt;  // "ImageID: reason" (also in corrupt_images.txt)
  int64_t linked = 0, copied = 0, existing = 0;       // how images got in place
  int64_t labels_written = 0, labels_unchanged = 0;
  std::vector<int64_t> per_class;  // boxes per target id
};

struct OpenImagesReport {
  std::vector<std::string> names;          // target class names by id
  std::vector<std::string> remap_missing;  // table display names absent from the descriptions
  std::vector<OpenImagesSplitReport> splits;
  std::string data_yaml;
  std::string output_state;                // "new", "resumed" (same inputs as before) or "replaced"
  int64_t files_removed = 0;               // files of earlier runs removed (replaced or stale)
};

// Throws DataError on missing inputs, (unless lenient) a malformed row, or an
// output folder it may not write into (see above).
OpenImagesReport import_openimages(const OpenImagesOptions& opt);

// Per-class table and totals, as the CLI prints them at the end.
std::string format_report(const OpenImagesReport& r);

// The class-descriptions CSV as (LabelName, DisplayName) rows.
std::vector<std::pair<std::string, std::string>> read_class_descriptions(const std::string& path);

}  // namespace auxft::datasets
