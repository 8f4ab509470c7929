#include "datasets/openimages_output.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "util/atomic_file.h"

namespace auxft::datasets {

using data::data_error;
using data::read_text_file;

namespace {

using nlohmann::json;

constexpr const char* kFormat = "auxft data openimages output";
constexpr int kVersion = 1;
const char* const kSplits[] = {"train", "val", "test"};

bool is_out_split(const std::string& s) { return s == "train" || s == "val" || s == "test"; }

// The single files an import may own besides its images and labels.
bool is_ownable_file(const std::string& rel) {
  if (rel == "data.yaml") return true;
  const auto slash = rel.find('/');
  if (slash == std::string::npos || !is_out_split(rel.substr(0, slash))) return false;
  const std::string name = rel.substr(slash + 1);
  return name == "missing_images.txt" || name == "corrupt_images.txt";
}

std::string hex64(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

uint64_t fnv1a64(std::string_view bytes) {
  uint64_t h = 1469598103934665603ull;
  for (unsigned char c : bytes) h = (h ^ c) * 1099511628211ull;
  return h;
}

std::string join(const std::vector<std::string>& items, const char* sep) {
  std::string s;
  for (const auto& i : items) s.append(s.empty() ? "" : sep).append(i);
  return s;
}

std::vector<std::string> split_names(const ImportInputs& in) {
  std::vector<std::string> s;
  for (const auto& c : in.csvs) s.push_back(c.split);
  return s;
}

// What differs between the inputs of the earlier import and this one, in words.
std::string describe_changes(const ImportInputs& was, const ImportInputs& now) {
  std::vector<std::string> why;
  if (was.src != now.src) why.push_back("source folder " + was.src + " -> " + now.src);
  if (was.remap_hash != now.remap_hash) why.push_back("another remap table");
  if (was.classes_hash != now.classes_hash) why.push_back("another class-descriptions file");
  if (split_names(was) != split_names(now))
    why.push_back("splits " + join(split_names(was), ",") + " -> " + join(split_names(now), ","));
  for (const auto& c : now.csvs)
    for (const auto& w : was.csvs) {
      if (w.split != c.split || w == c) continue;
      if (w.path != c.path) why.push_back(c.split + " CSV " + w.path + " -> " + c.path);
      else if (w.size != c.size)
        why.push_back(c.path + " changed (" + std::to_string(w.size) + " -> " + std::to_string(c.size) + " bytes)");
      else why.push_back(c.path + " was modified since");
    }
  return join(why, "; ");
}

// Our own manifest's temp file, left by a kill before its first rename.
bool is_manifest_temp(const std::string& name) {
  const std::string stem = std::string(kImportManifestName) + ".tmp.";
  return util::parse_temp_name(name, nullptr) && (name.rfind(stem, 0) == 0 || name.rfind("." + stem, 0) == 0);
}

// An earlier auxft (without the manifest) wrote data.yaml with this first line.
bool looks_like_unmarked_import(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_regular_file(dir / "data.yaml", ec)) return false;
  return read_text_file(dir / "data.yaml").rfind("# YOLO dataset written by `auxft data openimages`", 0) == 0;
}

// Throws unless dir is missing or empty (our manifest temp files aside).
void refuse_foreign_folder(const fs::path& dir) {
  std::error_code ec;
  if (!fs::exists(dir, ec)) return;
  std::vector<std::string> held;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (!is_manifest_temp(e.path().filename().string())) held.push_back(e.path().filename().string());
  if (held.empty()) return;
  std::sort(held.begin(), held.end());
  const size_t shown = std::min<size_t>(held.size(), 5);
  std::string what = join({held.begin(), held.begin() + static_cast<std::ptrdiff_t>(shown)}, ", ");
  if (held.size() > shown) what += ", ... (" + std::to_string(held.size()) + " entries)";
  std::string msg = "the output folder is not empty and was not made by `auxft data openimages` (it has no " +
                    std::string(kImportManifestName) + "); it holds " + what +
                    ". The importer writes only into a new or empty folder or one it made itself, so that it "
                    "never overwrites or deletes files it did not write: choose another --out";
  if (looks_like_unmarked_import(dir))
    msg += " (this looks like the output of an older auxft without the manifest; import it afresh into a new folder)";
  data_error(dir.string(), 0, msg);
}

json inputs_to_json(const ImportInputs& in) {
  json csvs = json::array();
  for (const auto& c : in.csvs)
    csvs.push_back({{"split", c.split}, {"path", c.path}, {"size", c.size}, {"mtime_ns", c.mtime_ns}});
  return {{"src", in.src}, {"remap_fnv1a64", in.remap_hash}, {"classes_fnv1a64", in.classes_hash}, {"csvs", csvs}};
}

ImportInputs inputs_from_json(const json& j) {
  ImportInputs in;
  in.src = j.at("src").get<std::string>();
  in.remap_hash = j.at("remap_fnv1a64").get<std::string>();
  in.classes_hash = j.at("classes_fnv1a64").get<std::string>();
  for (const auto& c : j.at("csvs"))
    in.csvs.push_back({c.at("split").get<std::string>(), c.at("path").get<std::string>(),
                       c.at("size").get<int64_t>(), c.at("mtime_ns").get<int64_t>()});
  return in;
}

void insert_sorted(std::vector<std::string>& v, const std::string& s) {
  const auto it = std::lower_bound(v.begin(), v.end(), s);
  if (it == v.end() || *it != s) v.insert(it, s);
}

std::vector<std::string> sorted_unique(std::vector<std::string> v) {
  std::sort(v.begin(), v.end());
  v.erase(std::unique(v.begin(), v.end()), v.end());
  return v;
}

}  // namespace

bool is_plain_image_id(const std::string& id) {
  if (id.empty() || id.size() > 128) return false;
  for (unsigned char c : id)
    if (!(std::isalnum(c) || c == '_' || c == '-')) return false;
  return true;
}

ImportInputs::Csv ImportInputs::csv_identity(const std::string& split, const fs::path& path) {
  std::error_code ec;
  Csv c{split, fs::absolute(path).lexically_normal().string(), 0, 0};
  c.size = static_cast<int64_t>(fs::file_size(path, ec));
  if (ec) data_error(path.string(), 0, "cannot stat annotation CSV: " + ec.message());
  const auto t = fs::last_write_time(path, ec);
  if (ec) data_error(path.string(), 0, "cannot stat annotation CSV: " + ec.message());
  c.mtime_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count();
  return c;
}

std::string ImportInputs::hash_file(const fs::path& path) { return hex64(fnv1a64(read_text_file(path))); }

const char* output_state_name(OutputState s) {
  switch (s) {
    case OutputState::kNew: return "new";
    case OutputState::kResumed: return "resumed";
    case OutputState::kReplaced: return "replaced";
  }
  return "?";
}

ImportOutput ImportOutput::claim(const fs::path& dir, const ImportInputs& inputs, bool replace) {
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    data_error(dir.string(), 0, "the output path exists and is not a folder");
  ImportOutput out;
  out.dir_ = dir;
  out.inputs_ = inputs;
  const fs::path manifest = dir / kImportManifestName;
  if (!fs::exists(manifest, ec)) {
    refuse_foreign_folder(dir);
    util::remove_stale_temp_files(dir);  // a manifest temp of a run killed before its first rename
    out.save();  // marks the folder as ours before anything else is written
    return out;
  }
  ImportOutput earlier;
  earlier.dir_ = dir;
  earlier.load(manifest);
  // Temp files of a killed run of ours (their writer is gone).
  util::remove_stale_temp_files(dir);
  for (const char* s : kSplits)
    for (const fs::path& sub : {fs::path(s), fs::path(s) / "images", fs::path(s) / "labels"})
      util::remove_stale_temp_files(dir / sub);
  if (earlier.inputs_ == inputs) {
    earlier.state_ = OutputState::kResumed;
    return earlier;
  }
  if (!replace) {
    size_t owned = earlier.files_.size();
    for (const auto& [split, ids] : earlier.images_) owned += 2 * ids.size();
    data_error(dir.string(), 0,
               "the folder holds an import made from other inputs (" + describe_changes(earlier.inputs_, inputs) +
                   "); re-run with --replace to delete the " + std::to_string(owned) +
                   " files that import wrote (listed in " + manifest.string() +
                   "; nothing else is touched) and import afresh, or choose another --out");
  }
  // The old manifest stays until its files are gone: a kill in between
  // leaves them listed, and the next --replace run finishes the removal.
  earlier.remove_everything_owned();
  out.state_ = OutputState::kReplaced;
  out.removed_ = earlier.removed_;
  out.save();
  return out;
}

void ImportOutput::claim_images(const std::string& split, const std::vector<std::string>& ids) {
  std::vector<std::string>& owned = images_[split];
  std::vector<std::string> merged;
  const std::vector<std::string> fresh = sorted_unique(ids);
  std::set_union(owned.begin(), owned.end(), fresh.begin(), fresh.end(), std::back_inserter(merged));
  if (merged.size() == owned.size()) return;
  owned = std::move(merged);
  save();
}

void ImportOutput::settle_images(const std::string& split, const std::vector<std::string>& ids) {
  std::vector<std::string> now = sorted_unique(ids);
  std::vector<std::string>& owned = images_[split];
  std::vector<std::string> stale;
  std::set_difference(owned.begin(), owned.end(), now.begin(), now.end(), std::back_inserter(stale));
  for (const auto& id : stale) {
    remove_owned(fs::path(split) / "images" / (id + ".jpg"));
    remove_owned(fs::path(split) / "labels" / (id + ".txt"));
  }
  owned = std::move(now);
  if (owned.empty()) images_.erase(split);
  save();
}

void ImportOutput::claim_file(const std::string& rel) {
  if (std::binary_search(files_.begin(), files_.end(), rel)) return;
  insert_sorted(files_, rel);
  save();
}

void ImportOutput::release_file(const std::string& rel) {
  const auto it = std::lower_bound(files_.begin(), files_.end(), rel);
  if (it == files_.end() || *it != rel) return;  // not ours: never removed
  remove_owned(rel);
  files_.erase(it);
  save();
}

void ImportOutput::save() {
  json images = json::object();
  for (const auto& [split, ids] : images_) images[split] = ids;
  const json j = {{"format", kFormat}, {"version", kVersion}, {"inputs", inputs_to_json(inputs_)},
                  {"files", files_},   {"images", images}};
  std::string text = j.dump(1) + "\n";
  if (text == saved_) return;
  util::write_file_if_changed(dir_ / kImportManifestName, text);
  saved_ = std::move(text);
}

void ImportOutput::load(const fs::path& manifest) {
  saved_ = read_text_file(manifest);
  const auto bad = [&](const std::string& why) {
    data_error(manifest.string(), 0,
               "unreadable import manifest (" + why +
                   "); the importer will not guess which files in this folder are its own: choose another --out, "
                   "or delete the folder yourself");
  };
  try {
    const json j = json::parse(saved_);
    if (j.at("format").get<std::string>() != kFormat || j.at("version").get<int>() != kVersion)
      bad("unknown format or version");
    inputs_ = inputs_from_json(j.at("inputs"));
    files_ = sorted_unique(j.at("files").get<std::vector<std::string>>());
    for (const auto& f : files_)
      if (!is_ownable_file(f)) bad("'" + f + "' is not a file the importer writes");
    for (const auto& [split, ids] : j.at("images").items()) {
      if (!is_out_split(split)) bad("unknown split '" + split + "'");
      images_[split] = sorted_unique(ids.get<std::vector<std::string>>());
      for (const auto& id : images_[split])
        if (!is_plain_image_id(id)) bad("bad ImageID '" + id + "'");
    }
  } catch (const json::exception& e) {
    bad(e.what());
  }
}

void ImportOutput::remove_everything_owned() {
  for (const auto& f : files_) remove_owned(f);
  for (const auto& [split, ids] : images_)
    for (const auto& id : ids) {
      remove_owned(fs::path(split) / "images" / (id + ".jpg"));
      remove_owned(fs::path(split) / "labels" / (id + ".txt"));
    }
  // The folders the import made, where they are now empty (remove() leaves a non-empty one).
  std::error_code ec;
  for (const char* s : kSplits)
    for (const fs::path& sub : {fs::path(s) / "images", fs::path(s) / "labels", fs::path(s)}) fs::remove(dir_ / sub, ec);
  files_.clear();
  images_.clear();
}

// Removes a file the manifest lists; a folder that took its place is left alone.
void ImportOutput::remove_owned(const fs::path& rel) {
  const fs::path p = dir_ / rel;
  std::error_code ec;
  const auto st = fs::symlink_status(p, ec);
  if (ec || !(fs::is_regular_file(st) || fs::is_symlink(st))) return;
  if (!fs::remove(p, ec) && ec) data_error(p.string(), 0, "cannot remove a file of the earlier import: " + ec.message());
  ++removed_;
}

}  // namespace auxft::datasets
