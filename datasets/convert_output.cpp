#include "datasets/convert_output.h"

#include <algorithm>
#include <set>

#include "util/atomic_file.h"

namespace auxft::datasets {

using data::data_error;
using data::read_text_file;
using nlohmann::json;

namespace {

constexpr const char* kFormat = "auxft data convert output";
constexpr int kVersion = 1;

std::vector<std::string> sorted_unique(std::vector<std::string> v) {
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
  return v;
}

// A path the converters write: relative, inside DIR, not the manifest.
bool is_ownable(const std::string& rel) {
  const fs::path p(rel);
  if (rel.empty() || p.is_absolute() || rel == kConvertManifestName) return false;
  for (const auto& part : p)
    if (part == ".." || part == ".") return false;
  return true;
}

// "key: old -> new" for each input that differs.
std::string describe_changes(const std::string& was_tool, const json& was, const std::string& tool, const json& now) {
  if (was_tool != tool) return "made by `auxft data " + was_tool + "`, this is `auxft data " + tool + "`";
  std::string why;
  std::set<std::string> keys;
  for (const auto& [k, v] : was.items()) keys.insert(k);
  for (const auto& [k, v] : now.items()) keys.insert(k);
  for (const auto& k : keys) {
    const json a = was.contains(k) ? was[k] : json(), b = now.contains(k) ? now[k] : json();
    if (a == b) continue;
    why += (why.empty() ? "" : "; ") + k + " " + a.dump() + " -> " + b.dump();
  }
  return why;
}

bool is_manifest_temp(const std::string& name) {
  return util::parse_temp_name(name, nullptr) && name.rfind(std::string(kConvertManifestName) + ".tmp.", 0) == 0;
}

void refuse_foreign_folder(const fs::path& dir, const std::string& tool) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) return;
  std::vector<std::string> held;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (!is_manifest_temp(e.path().filename().string())) held.push_back(e.path().filename().string());
  if (held.empty()) return;
  std::sort(held.begin(), held.end());
  std::string what;
  for (size_t i = 0; i < std::min<size_t>(held.size(), 5); ++i) what += (i ? ", " : "") + held[i];
  if (held.size() > 5) what += ", ... (" + std::to_string(held.size()) + " entries)";
  data_error(dir.string(), 0,
             "the output folder is not empty and was not made by `auxft data " + tool + "` (it has no " +
                 kConvertManifestName + "); it holds " + what +
                 ". The converter writes only into a new or empty folder or one it made itself, so that it never "
                 "overwrites or deletes files it did not write: choose another --out");
}

}  // namespace

ConvertOutput ConvertOutput::claim(const fs::path& dir, const std::string& tool, const json& inputs, bool replace) {
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    data_error(dir.string(), 0, "the output path exists and is not a folder");
  ConvertOutput out;
  out.dir_ = dir;
  out.tool_ = tool;
  out.inputs_ = inputs;
  const fs::path manifest = dir / kConvertManifestName;
  if (!fs::exists(manifest, ec)) {
    refuse_foreign_folder(dir, tool);
    util::remove_stale_temp_files(dir);
    out.save();  // marks the folder as ours before anything else is written
    return out;
  }
  ConvertOutput earlier;
  earlier.dir_ = dir;
  earlier.load(manifest);
  earlier.remove_stale_temps();
  if (earlier.tool_ == tool && earlier.inputs_ == inputs) {
    earlier.state_ = OutputState::kResumed;
    return earlier;
  }
  if (!replace)
    data_error(dir.string(), 0,
               "the folder holds a conversion made from other inputs (" +
                   describe_changes(earlier.tool_, earlier.inputs_, tool, inputs) + "); re-run with --replace to delete the " +
                   std::to_string(earlier.files_.size()) + " files it wrote (listed in " + manifest.string() +
                   "; nothing else is touched) and convert afresh, or choose another --out");
  // The old manifest stays until its files are gone, so a killed --replace
  // leaves them listed and the next one finishes the removal.
  earlier.remove_everything_owned();
  out.state_ = OutputState::kReplaced;
  out.removed_ = earlier.removed_;
  out.save();
  return out;
}

void ConvertOutput::own(const std::vector<std::string>& rels) {
  std::vector<std::string> merged = files_;
  for (const auto& r : rels) {
    if (!is_ownable(r)) throw std::logic_error("converter output path '" + r + "' is not inside the folder");
    merged.push_back(r);
  }
  files_ = sorted_unique(std::move(merged));
  save();
}

void ConvertOutput::settle(const std::vector<std::string>& rels) {
  const std::vector<std::string> now = sorted_unique(rels);
  std::vector<std::string> stale;
  std::set_difference(files_.begin(), files_.end(), now.begin(), now.end(), std::back_inserter(stale));
  for (const auto& r : stale) remove_owned(r);
  files_ = now;
  save();
}

void ConvertOutput::save() {
  const json j = {{"format", kFormat}, {"version", kVersion}, {"tool", tool_}, {"inputs", inputs_}, {"files", files_}};
  std::string text = j.dump(1) + "\n";
  if (text == saved_) return;
  util::write_file_if_changed(dir_ / kConvertManifestName, text);
  saved_ = std::move(text);
}

void ConvertOutput::load(const fs::path& manifest) {
  saved_ = read_text_file(manifest);
  const auto bad = [&](const std::string& why) {
    data_error(manifest.string(), 0,
               "unreadable converter manifest (" + why +
                   "); the converter will not guess which files in this folder are its own: choose another --out, "
                   "or delete the folder yourself");
  };
  try {
    const json j = json::parse(saved_);
    if (j.at("format").get<std::string>() != kFormat || j.at("version").get<int>() != kVersion)
      bad("unknown format or version");
    tool_ = j.at("tool").get<std::string>();
    inputs_ = j.at("inputs");
    files_ = sorted_unique(j.at("files").get<std::vector<std::string>>());
    for (const auto& f : files_)
      if (!is_ownable(f)) bad("'" + f + "' is not a file inside the folder");
  } catch (const json::exception& e) {
    bad(e.what());
  }
}

void ConvertOutput::remove_everything_owned() {
  std::set<fs::path> folders;
  for (const auto& f : files_) {
    remove_owned(f);
    for (fs::path p = fs::path(f).parent_path(); !p.empty(); p = p.parent_path()) folders.insert(p);
  }
  // Deepest first; remove() leaves a folder that still holds something.
  std::error_code ec;
  for (auto it = folders.rbegin(); it != folders.rend(); ++it) fs::remove(dir_ / *it, ec);
  files_.clear();
}

// Removes a file the manifest lists; a folder that took its place is left alone.
void ConvertOutput::remove_owned(const std::string& rel) {
  const fs::path p = dir_ / rel;
  std::error_code ec;
  const auto st = fs::symlink_status(p, ec);
  if (ec || !(fs::is_regular_file(st) || fs::is_symlink(st))) return;
  if (!fs::remove(p, ec) && ec) data_error(p.string(), 0, "cannot remove a file of the earlier conversion: " + ec.message());
  ++removed_;
}

// Temp files of a killed run of ours, in every folder we write into.
void ConvertOutput::remove_stale_temps() const {
  std::set<fs::path> folders = {dir_};
  for (const auto& f : files_) folders.insert(dir_ / fs::path(f).parent_path());
  for (const auto& d : folders) util::remove_stale_temp_files(d);
}

}  // namespace auxft::datasets
