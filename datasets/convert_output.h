// The output folder of the raw-dataset converters (`auxft data perseg`,
// `auxft data core50`; docs/data.md "Real datasets") and what a converter
// owns in it. The rules are those of the OpenImages importer
// (openimages_output.h), for a flat list of files:
//
// A manifest DIR/.auxft-convert.json, written atomically before anything
// else, records the converter, its inputs (a JSON object: the source folder
// and every option that changes what is written) and every file it wrote or
// is about to write (a file is listed before it is created).
//
//  - A missing or empty folder becomes a new output.
//  - Our manifest, same converter and inputs: the run resumes; files that
//    are no longer produced are removed (settle), files with the same bytes
//    are not rewritten, so a re-run of a complete conversion writes nothing.
//  - Our manifest, other inputs: refused naming what changed, or with
//    `replace` every file the earlier run wrote is removed first.
//  - Any other non-empty folder is refused and left untouched.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "data/files.h"
#include "datasets/openimages_output.h"  // OutputState

namespace auxft::datasets {

inline constexpr const char* kConvertManifestName = ".auxft-convert.json";

class ConvertOutput {
 public:
  // Claims `dir` for `tool` ("perseg", "core50") made from `inputs`. Throws
  // DataError on a foreign non-empty folder, on other inputs without
  // `replace`, or on an unreadable manifest.
  static ConvertOutput claim(const fs::path& dir, const std::string& tool, const nlohmann::json& inputs,
                             bool replace);

  OutputState state() const { return state_; }
  int64_t files_removed() const { return removed_; }
  const fs::path& dir() const { return dir_; }

  // Before writing them: the files (paths relative to DIR) become ours.
  void own(const std::vector<std::string>& rels);
  // After writing: we own exactly `rels`; owned files not in it are removed.
  void settle(const std::vector<std::string>& rels);

 private:
  fs::path dir_;
  std::string tool_;
  nlohmann::json inputs_;
  OutputState state_ = OutputState::kNew;
  std::vector<std::string> files_;  // sorted, relative to dir_
  std::string saved_;
  int64_t removed_ = 0;

  void save();
  void load(const fs::path& manifest);
  void remove_everything_owned();
  void remove_owned(const std::string& rel);
  void remove_stale_temps() const;
};

}  // namespace auxft::datasets
