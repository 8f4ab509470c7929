// A hand-made OpenImages tree for the importer tests, and folder snapshots.
#pragma once

#include <map>
#include <string>

#include "datasets/openimages.h"
#include "tests/support/data_test_util.h"

namespace auxft::datasets::testing {

using namespace auxft::data::testing;  // fresh_dir, write_text, fs, ... (tests/support/data_test_util.h)

inline const char* kOiHeader =
    "ImageID,Source,LabelName,Confidence,XMin,XMax,YMin,YMax,IsOccluded,IsTruncated,IsGroupOf,IsDepiction,IsInside\n";

// Mug (/m/mug) and Coffee cup (/m/cup) -> mug (3); Tennis ball -> ball (11);
// Person is not in the remap table.
inline void write_oi_descriptions(const fs::path& src) {
  write_text(src / "oidv6-class-descriptions.csv",
             "LabelName,DisplayName\n/m/mug,Mug\n/m/cup,Coffee cup\n/m/tb,Tennis ball\n/m/p,Person\n");
}

// The validation rows of make_oi_tree.
inline const char* kOiValidationRows =
    "aaaa000000000001,xclick,/m/mug,1,0.1,0.5,0.2,0.6,0,0,0,0,0\n"       // kept
    "aaaa000000000001,xclick,/m/cup,1,0.0,1.0,0.0,0.5,1,0,0,-1,0\n"      // kept (-1 is not 1)
    "aaaa000000000001,xclick,/m/tb,1,0.2,0.4,0.2,0.4,0,0,0,1,0\n"        // depiction: dropped
    "aaaa000000000001,xclick,/m/p,1,0.2,0.4,0.2,0.4,0,0,0,0,0\n"         // not remapped
    "aaaa000000000002,xclick,/m/tb,1,0.25,0.75,0.5,1.0,0,0,1,0,0\n"      // kept (group-of unused)
    "aaaa000000000002,xclick,/m/tb,1,0.25,0.75,0.5,1.0,0,0,1,0,0\n"      // exact duplicate
    "aaaa000000000003,xclick,/m/p,1,0.2,0.4,0.2,0.4,0,0,0,0,0\n"         // image with no kept box
    "aaaa000000000004,xclick,/m/mug,1,0.3,0.4,0.3,0.4,0,0,0,0,0\n";      // image missing on disk

// root/oi: descriptions, the validation CSV above, images 1-3 (4 is missing).
inline fs::path make_oi_tree(const fs::path& root) {
  const fs::path src = root / "oi";
  write_oi_descriptions(src);
  write_text(src / "validation-annotations-bbox.csv", std::string(kOiHeader) + kOiValidationRows);
  for (const char* id : {"aaaa000000000001", "aaaa000000000002", "aaaa000000000003"})
    write_image(src / "validation" / (std::string(id) + ".jpg"), 64, 48);
  return src;
}

inline OpenImagesOptions oi_options(const fs::path& src, const fs::path& out) {
  OpenImagesOptions o;
  o.src = src.string();
  o.out = out.string();
  o.quiet = true;
  return o;
}

// Every file under dir (relative path -> content, an image as its size and
// hash so that a difference prints short); folders as "<rel>/".
inline std::map<std::string, std::string> snapshot(const fs::path& dir) {
  std::map<std::string, std::string> s;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string rel = fs::relative(e.path(), dir).string();
    if (e.is_directory()) {
      s[rel + "/"] = "";
      continue;
    }
    std::string content = read_text(e.path());
    if (e.path().extension() == ".jpg")
      content = "jpeg, " + std::to_string(content.size()) + " bytes, hash " +
                std::to_string(std::hash<std::string>{}(content));
    s[rel] = std::move(content);
  }
  return s;
}

// The snapshot with the absolute output folder in data.yaml's `path:` made
// neutral, so two outputs of the same import in different folders compare equal.
inline std::map<std::string, std::string> snapshot_neutral(const fs::path& dir) {
  auto s = snapshot(dir);
  auto it = s.find("data.yaml");
  if (it != s.end()) {
    const std::string abs = fs::absolute(dir).lexically_normal().string();
    const auto pos = it->second.find(abs);
    if (pos != std::string::npos) it->second.replace(pos, abs.size(), "OUT");
  }
  return s;
}

}  // namespace auxft::datasets::testing
