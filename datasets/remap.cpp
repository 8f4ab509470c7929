#include "datasets/remap.h"

#include <charconv>
#include <cstdlib>
#include <filesystem>
#include <map>

#include "datasets/csv.h"
#include "data/files.h"

namespace auxft::datasets {

using data::data_error;
using data::DataError;

ClassRemap ClassRemap::load(const std::string& path) {
  CsvReader csv(path);
  std::vector<std::string> row;
  if (!csv.next(row)) data_error(path, 0, "empty remap table");
  const int c_name = CsvReader::find_column(row, "openimages_display_name");
  const int c_class = CsvReader::find_column(row, "target_class");
  const int c_id = CsvReader::find_column(row, "target_id");
  if (c_name < 0 || c_class < 0 || c_id < 0)
    data_error(path, csv.line(),
               "header must have columns openimages_display_name,target_class,target_id");
  ClassRemap r;
  std::map<int, std::string> id_to_name;
  while (csv.next(row)) {
    if (row.size() != 3) data_error(path, csv.line(), "expected 3 fields, got " + std::to_string(row.size()));
    RemapEntry e{row[c_name], row[c_class], -1};
    const std::string& id_text = row[c_id];
    const auto res = std::from_chars(id_text.data(), id_text.data() + id_text.size(), e.target_id);
    if (res.ec != std::errc() || res.ptr != id_text.data() + id_text.size() || e.target_id < 0)
      data_error(path, csv.line(), "bad target_id '" + id_text + "'");
    if (e.display_name.empty() || e.target_class.empty())
      data_error(path, csv.line(), "empty display name or target class");
    if (r.by_name_.count(e.display_name))
      data_error(path, csv.line(), "duplicate display name '" + e.display_name + "'");
    auto [it, fresh] = id_to_name.emplace(e.target_id, e.target_class);
    if (!fresh && it->second != e.target_class)
      data_error(path, csv.line(), "id " + id_text + " is both '" + it->second + "' and '" + e.target_class + "'");
    for (const auto& [id, name] : id_to_name)
      if (name == e.target_class && id != e.target_id)
        data_error(path, csv.line(), "class '" + name + "' has ids " + std::to_string(id) + " and " + id_text);
    r.by_name_.emplace(e.display_name, r.entries_.size());
    r.entries_.push_back(std::move(e));
  }
  if (r.entries_.empty()) data_error(path, 0, "remap table has no rows");
  int expect = 0;
  for (const auto& [id, name] : id_to_name) {
    if (id != expect) data_error(path, 0, "target ids are not 0..N-1: id " + std::to_string(expect) + " is missing");
    r.names_.push_back(name);
    ++expect;
  }
  return r;
}

const RemapEntry* ClassRemap::find(const std::string& display_name) const {
  const auto it = by_name_.find(display_name);
  return it == by_name_.end() ? nullptr : &entries_[it->second];
}

std::string find_table(const std::string& name) {
  namespace fs = std::filesystem;
  std::vector<fs::path> tried;
  if (const char* env = std::getenv("AUXFT_TABLES_DIR")) tried.push_back(fs::path(env) / name);
#ifdef AUXFT_TABLES_DIR
  tried.push_back(fs::path(AUXFT_TABLES_DIR) / name);
#endif
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path dir = exe.parent_path();
    tried.push_back(dir / ".." / "share" / "auxft" / name);
    tried.push_back(dir / ".." / ".." / "data" / "tables" / name);
    tried.push_back(dir / ".." / "data" / "tables" / name);
  }
  for (const auto& p : tried)
    if (fs::is_regular_file(p, ec)) return p.lexically_normal().string();
  std::string msg = "cannot find data table '" + name + "'; tried:";
  for (const auto& p : tried) msg += "\n  " + p.lexically_normal().string();
  msg += "\n(set AUXFT_TABLES_DIR or pass the file explicitly)";
  throw DataError(msg);
}

}  // namespace auxft::datasets
