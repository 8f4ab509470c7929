// The output folder of `auxft data openimages` and what the importer owns in
// it (docs/data.md §3 "Re-runs").
//
// A manifest DIR/.auxft-openimages.json, written atomically before anything
// else, marks a folder as an import's output. It records the inputs the
// import was made from and every file the import wrote (or was about to
// write: a file is listed before it is created, so a killed run leaves no
// unlisted file). The importer only ever deletes files listed there.
//
//  - A missing or empty folder becomes a new output.
//  - Our manifest with the same inputs: the run resumes; files of images that
//    are no longer placed (their source went missing or corrupt) are removed,
//    so the folder ends up exactly as a fresh import would leave it, and a
//    re-run of a complete import rewrites nothing.
//  - Our manifest with other inputs: refused (DataError naming the folder and
//    what changed), or with `replace` every file the earlier import wrote is
//    removed first.
//  - Any other non-empty folder is refused and left untouched.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "data/files.h"

namespace auxft::datasets {

namespace fs = std::filesystem;

inline constexpr const char* kImportManifestName = ".auxft-openimages.json";

// ImageIDs become file names: only what OpenImages uses (hex) plus the usual
// name characters, never a path separator.
bool is_plain_image_id(const std::string& id);

// What an import is made from. Two imports with equal inputs write the same
// files (the placement mode and --lenient do not change what is written).
struct ImportInputs {
  struct Csv {
    std::string split;  // output split: train / val / test
    std::string path;   // absolute
    int64_t size = 0, mtime_ns = 0;
    bool operator==(const Csv&) const = default;
  };
  std::string src;           // absolute source folder
  std::string remap_hash;    // FNV-1a 64 (hex) of the remap table's bytes
  std::string classes_hash;  // same, of the class-descriptions CSV
  std::vector<Csv> csvs;     // in import order
  bool operator==(const ImportInputs&) const = default;

  // Fills size and mtime_ns of a CSV (throws DataError naming it if unreadable).
  static Csv csv_identity(const std::string& split, const fs::path& path);
  static std::string hash_file(const fs::path& path);
};

enum class OutputState { kNew, kResumed, kReplaced };
const char* output_state_name(OutputState s);  // "new", "resumed", "replaced"

class ImportOutput {
 public:
  // Claims `dir` for an import of `inputs` as described above. Throws
  // DataError on a foreign non-empty folder, on other inputs without
  // `replace`, or on an unreadable manifest.
  static ImportOutput claim(const fs::path& dir, const ImportInputs& inputs, bool replace);

  OutputState state() const { return state_; }
  int64_t files_removed() const { return removed_; }
  const fs::path& dir() const { return dir_; }

  // Before placing them: the images (DIR/<split>/images/<id>.jpg and
  // labels/<id>.txt) become ours. Saves the manifest when it changes.
  void claim_images(const std::string& split, const std::vector<std::string>& ids);
  // After placing: the split owns exactly `ids`; the files of the images it
  // owned before and not now are removed.
  void settle_images(const std::string& split, const std::vector<std::string>& ids);
  // A single file relative to DIR ("data.yaml", "val/missing_images.txt"):
  // claim before writing it; release removes it if it is ours.
  void claim_file(const std::string& rel);
  void release_file(const std::string& rel);

 private:
  fs::path dir_;
  ImportInputs inputs_;
  OutputState state_ = OutputState::kNew;
  std::map<std::string, std::vector<std::string>> images_;  // split -> sorted ImageIDs
  std::vector<std::string> files_;                          // sorted
  std::string saved_;  // the manifest text last written or read
  int64_t removed_ = 0;

  void save();
  void load(const fs::path& manifest);
  void remove_everything_owned();
  void remove_owned(const fs::path& rel);
};

}  // namespace auxft::datasets
