// The AuXFT class remap: 56 OpenImages display names onto the 31 target
// classes (ids 0..30), as the reference's OI_subset.py does. The table is a
// CSV with columns openimages_display_name,target_class,target_id; the copy
// the tool uses is data/tables/openimages_auxft31.csv (see find_table).
#pragma once

#include <string>
#include <unordered_map>
#include <vector>

namespace auxft::datasets {

struct RemapEntry {
  std::string display_name;  // OpenImages DisplayName, e.g. "Coffee cup"
  std::string target_class;  // e.g. "mug"
  int target_id = 0;         // e.g. 3
};

class ClassRemap {
 public:
  // Throws DataError "file:line: ..." on a malformed row, a negative or
  // inconsistent id (one name with two ids or one id with two names), a
  // duplicate display name, or a gap in the ids.
  static ClassRemap load(const std::string& path);

  const std::vector<RemapEntry>& entries() const { return entries_; }  // table order
  const std::vector<std::string>& names() const { return names_; }     // target names by id
  int num_classes() const { return static_cast<int>(names_.size()); }
  // The entry of an OpenImages display name (exact match), or null.
  const RemapEntry* find(const std::string& display_name) const;

 private:
  std::vector<RemapEntry> entries_;
  std::vector<std::string> names_;
  std::unordered_map<std::string, size_t> by_name_;
};

// Locates a file of the data/tables folder. Tried in order:
//   1. $AUXFT_TABLES_DIR/<name>                     (an explicit override)
//   2. <source tree>/data/tables/<name>             (compiled in; works in a build tree)
//   3. <exe dir>/../share/auxft/<name>              (an installed tree)
//   4. <exe dir>/../../data/tables/<name>, <exe dir>/../data/tables/<name>
//      (an executable in build/apps or build/ of a moved checkout)
// Throws DataError listing every path tried when none exists.
std::string find_table(const std::string& name);

inline const char* kRemapTableName = "openimages_auxft31.csv";

}  // namespace auxft::datasets
