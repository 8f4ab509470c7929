// `auxft data synth`: the synthetic benchmark (docs/data.md describes it).
//
// It writes, under out/:
//  openimages/  a detector pre-training set in the OpenImages on-disk layout,
//               so `auxft data openimages --src out/openimages` is exercised
//               for real: oidv6-class-descriptions.csv, {oidv6-train,
//               validation,test}-annotations-bbox.csv and {train,validation,
//               test}/<ImageID>.jpg. Rows use OpenImages display names from
//               the AuXFT remap table, plus rows the importer must drop: a
//               distractor class outside the table and IsDepiction == 1
//               objects on posters. ground_truth.json holds the per-class box
//               counts the import must produce (after remap and filter).
//  pod/         a personalization set laid out like POD: per coarse class 3
//               personal instances (never used in openimages/), 5 training
//               images each (train/), 3 validation scenes each (alone, with
//               the same class's other instances, with other classes) in
//               light and dark (val_light/, val_dark/, both in val/), crops
//               around the instance (val_crop*/), YOLO labels with fine ids,
//               class_to_images.json and data.yaml (names = fine names,
//               coarse_names = the 31 AuXFT classes, fine_names, idmap).
// SynthOptions::world picks the appearance model: v1 (instances differ by
// hue) or v2 (a class is its shape and colour family; instances differ by
// pattern, placement and marks; datasets/synth_world_v2.h, docs/data.md §4.1).
// Deterministic for a seed: every image is a pure function of (seed, split,
// index), so the thread count does not change the output.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace auxft::datasets {

struct SynthOptions {
  std::string out;
  uint64_t seed = 0;
  std::string world = "v1";     // "v1" (hue-coded instances) or "v2" (shape classes, colour families; docs/data.md §4.1)
  std::string scale = "small";  // v1: "small" (seconds; tests, default job) or "full"; v2: "small" or "paper"
  std::string remap;            // remap table; empty = find_table(kRemapTableName)
  int threads = 0;              // 0 = hardware concurrency; 1..util::kMaxThreads, else std::invalid_argument
  bool quiet = false;
  // Overrides of the scale's image counts (>= 0), for tests.
  int train_images = -1, val_images = -1, test_images = -1;
  bool write_pod = true;
};

struct SynthSplitTruth {
  std::string split;               // OpenImages split name
  int64_t images = 0;              // images rendered
  int64_t images_with_boxes = 0;   // images the importer must write (>= 1 kept box)
  int64_t rows = 0;                // CSV rows
  int64_t depiction_rows = 0, distractor_rows = 0;
  std::vector<int64_t> per_class;  // kept boxes per AuXFT target id
};

struct SynthReport {
  std::string openimages_dir, pod_dir;
  std::vector<std::string> target_names;  // the 31 names
  std::vector<SynthSplitTruth> splits;
  int64_t pod_train_images = 0, pod_val_images = 0;
  int64_t files_written = 0;              // files whose content changed (0 on an identical re-run)
};

SynthReport generate_synth(const SynthOptions& opt);

// Reads openimages/ground_truth.json back (as the tests do).
std::vector<SynthSplitTruth> read_synth_ground_truth(const std::string& path);

}  // namespace auxft::datasets
