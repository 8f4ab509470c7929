// Pieces the raw-dataset converters (perseg_convert.h, core50_convert.h)
// share: the evaluation-set meta (class names, fine -> coarse idmap), the
// seeded episode draw, YOLO label lines, and writing a planned output through
// ConvertOutput (convert_output.h).
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "data/files.h"

namespace auxft::datasets {

namespace fs = std::filesystem;

// coarse_names, fine_names and idmap of an evaluation set, from --meta or
// the project's table data/tables/<set>.yaml.
struct EvalMeta {
  std::string file;
  std::string hash;  // FNV-1a 64 (hex) of the yaml's bytes: an input of the conversion
  std::vector<std::string> coarse_names, fine_names;
  std::vector<int> idmap;  // fine id -> coarse id, -1 where unmapped
};
// Throws DataError naming the yaml when it lacks fine_names, coarse_names or idmap.
EvalMeta load_eval_meta(const std::string& meta_path, const std::string& table_name);

// The output's data.yaml: `train`/`val` = images_rel, names = fine names,
// plus coarse_names, fine_names and idmap (what EvalSet reads from
// <root>/data.yaml). Names are double-quoted, so any name reads back as itself.
std::string eval_meta_yaml(const EvalMeta& meta, const std::string& comment, const std::string& images_rel);

// A pixel box [x0, x1) x [y0, y1) as one YOLO row "cls cx cy w h\n",
// normalised by the image size, 6 decimals.
std::string yolo_row(int cls, int x0, int y0, int x1, int y1, int width, int height);

// The seeded episode draw: SplitMix64 keyed by (seed, shots, episode, fine
// id), so each class's draw depends on nothing else (subsampling other
// classes leaves it alone). A partial Fisher-Yates shuffle of the class's n
// images (in their sorted order) picks `support` positions, then up to
// `queries` more (0 = all the rest); both returned sorted.
struct EpisodeDraw {
  std::vector<size_t> support, query;
};
EpisodeDraw draw_episode(uint64_t seed, int shots, int episode, int fine, size_t n, size_t queries);

// [{"train": [...], "val": [...]}, ...] as the reference's episode files.
std::string episodes_json(const std::vector<std::pair<std::vector<std::string>, std::vector<std::string>>>& episodes);

// What a conversion writes, all paths relative to the output folder.
struct ConvertPlan {
  struct Image {
    fs::path src;
    std::string rel;
  };
  std::vector<Image> images;
  std::vector<std::pair<std::string, std::string>> texts;  // rel, bytes
};
struct ConvertWriteStats {
  std::string output_state;  // "new", "resumed" or "replaced"
  int64_t files_written = 0, files_removed = 0;
  int64_t linked = 0, copied = 0, existing = 0;  // how images got in place
};
// Claims `out` for `tool` with `inputs` (ConvertOutput::claim), lists every
// planned file, writes them (texts only where the bytes differ, images by
// data::place_file), then removes owned files no longer planned.
ConvertWriteStats write_plan(const fs::path& out, const std::string& tool, const nlohmann::json& inputs, bool replace,
                             const ConvertPlan& plan, data::PlaceMode place, bool quiet);

// FNV-1a 64 of a file's bytes, as 16 hex digits.
std::string hash_file_fnv(const fs::path& path);

}  // namespace auxft::datasets
