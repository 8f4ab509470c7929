#include "datasets/openimages.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <unordered_map>
#include <unordered_set>

#include "datasets/csv.h"
#include "data/image_check.h"
#include "data/labels.h"
#include "datasets/openimages_output.h"
#include "util/progress.h"
#include "util/atomic_file.h"
#include "datasets/remap.h"

namespace auxft::datasets {

using data::check_image_file;
using data::data_error;
using data::DataError;
using data::format_label_line;
using data::place_file;
using data::Placed;
using data::where;

namespace {

std::string first_existing(const std::vector<fs::path>& candidates) {
  std::error_code ec;
  for (const auto& p : candidates)
    if (fs::is_regular_file(p, ec)) return p.string();
  return {};
}

std::string out_split_name(const std::string& split) { return split == "validation" ? "val" : split; }

std::string find_annotations(const fs::path& src, const std::string& split) {
  std::vector<std::string> names;
  if (split == "train") names = {"oidv6-train-annotations-bbox.csv", "train-annotations-bbox.csv"};
  else names = {split + "-annotations-bbox.csv"};
  std::vector<fs::path> cands;
  for (const auto& n : names) cands.push_back(src / n);
  for (const auto& n : names) cands.push_back(src / "annotations" / n);
  cands.push_back(src / split / "labels" / "detections.csv");  // FiftyOne zoo layout
  return first_existing(cands);
}

std::string find_descriptions(const fs::path& src, const std::vector<std::string>& splits) {
  std::vector<fs::path> cands;
  for (const char* n : {"oidv6-class-descriptions.csv", "oidv7-class-descriptions.csv",
                        "class-descriptions-boxable.csv", "oidv7-class-descriptions-boxable.csv",
                        "class-descriptions.csv"}) {
    cands.push_back(src / n);
    cands.push_back(src / "metadata" / n);
  }
  cands.push_back(src / "metadata" / "classes.csv");
  for (const auto& s : splits) cands.push_back(src / s / "metadata" / "classes.csv");
  return first_existing(cands);
}

// Where an image of this split may be: flat, CVDF shard, FiftyOne.
fs::path find_image(const fs::path& src, const std::string& split, const std::string& id) {
  const std::string file = id + ".jpg";
  std::error_code ec;
  fs::path p = src / split / file;
  if (fs::is_regular_file(p, ec)) return p;
  p = src / (split + "_" + static_cast<char>(std::tolower(static_cast<unsigned char>(id[0])))) / file;
  if (fs::is_regular_file(p, ec)) return p;
  p = src / split / "data" / file;
  if (fs::is_regular_file(p, ec)) return p;
  return {};
}

bool parse_double(const std::string& t, double& v) {
  const auto res = std::from_chars(t.data(), t.data() + t.size(), v);
  return res.ec == std::errc() && res.ptr == t.data() + t.size() && std::isfinite(v);
}

// One label line as values. Two lines are equal exactly when their values
// are bit-equal: format_label_line prints the shortest round-trip form of
// each double, a one-to-one map.
struct BoxKey {
  int cls;
  double v[4];  // cx, cy, w, h
  bool operator==(const BoxKey& o) const { return cls == o.cls && std::memcmp(v, o.v, sizeof v) == 0; }
};

struct BoxKeyHash {
  size_t operator()(const BoxKey& k) const {
    uint64_t h = static_cast<uint64_t>(k.cls) * 0x9E3779B97F4A7C15ull;
    for (double d : k.v) h = (h ^ std::bit_cast<uint64_t>(d)) * 0x100000001B3ull + (h >> 29);
    return static_cast<size_t>(h);
  }
};

struct PendingImage {
  std::string id;
  std::string labels;          // label file content
  std::vector<int> classes;    // one per line, for the per-class counts
};

class RowErrors {
 public:
  RowErrors(const OpenImagesOptions& opt, int64_t& counter) : opt_(opt), counter_(counter) {}
  void report(const std::string& file, int64_t line, const std::string& why) {
    if (!opt_.lenient) data_error(file, line, why + " (use --lenient to skip bad rows)");
    ++counter_;
    if (printed_ < opt_.max_warnings && !opt_.quiet) {
      std::fprintf(stderr, "\nwarning: %s: %s (row skipped)\n", where(file, line).c_str(), why.c_str());
      ++printed_;
    }
  }

 private:
  const OpenImagesOptions& opt_;
  int64_t& counter_;
  int printed_ = 0;
};

// Streams one annotation CSV and collects the kept boxes per image.
std::vector<PendingImage> read_split_annotations(const std::string& csv_path,
                                                 const std::unordered_map<std::string, int>& mid_to_id,
                                                 const OpenImagesOptions& opt, OpenImagesSplitReport& rep) {
  CsvReader csv(csv_path);
  std::vector<std::string> row;
  if (!csv.next(row)) data_error(csv_path, 0, "empty annotation file");
  const std::vector<std::string> header = row;
  int col[7];
  const char* need[7] = {"ImageID", "LabelName", "XMin", "XMax", "YMin", "YMax", "IsDepiction"};
  for (int i = 0; i < 7; ++i) {
    col[i] = CsvReader::find_column(header, need[i]);
    if (col[i] < 0) data_error(csv_path, csv.line(), std::string("header has no column '") + need[i] + "'");
  }
  RowErrors errors(opt, rep.bad_rows);
  std::vector<PendingImage> images;
  std::unordered_map<std::string, size_t> index;
  // The lines each image has so far: duplicates are found in O(1), not by
  // searching the growing label text (quadratic on an image with many boxes).
  std::vector<std::unordered_set<BoxKey, BoxKeyHash>> seen;
  Progress bar(rep.split + ": reading " + fs::path(csv_path).filename().string(), csv.file_size(), "B",
               opt.quiet ? nullptr : stderr);
  while (csv.next(row)) {
    ++rep.rows;
    if ((rep.rows & 0x3FFF) == 0) bar.update(csv.bytes_read());
    if (row.size() != header.size()) {
      errors.report(csv_path, csv.line(), "expected " + std::to_string(header.size()) + " fields, got " +
                                              std::to_string(row.size()));
      continue;
    }
    const auto it = mid_to_id.find(row[col[1]]);
    if (it == mid_to_id.end()) continue;  // not one of the 56 source classes
    const std::string& dep = row[col[6]];
    if (dep != "0" && dep != "1" && dep != "-1") {
      errors.report(csv_path, csv.line(), "IsDepiction is '" + dep + "' (expected 1, 0 or -1)");
      continue;
    }
    if (dep == "1") {
      ++rep.depiction_dropped;
      continue;
    }
    const std::string& id = row[col[0]];
    if (!is_plain_image_id(id)) {
      errors.report(csv_path, csv.line(), "bad ImageID '" + id + "'");
      continue;
    }
    double x0, x1, y0, y1;
    if (!parse_double(row[col[2]], x0) || !parse_double(row[col[3]], x1) || !parse_double(row[col[4]], y0) ||
        !parse_double(row[col[5]], y1)) {
      errors.report(csv_path, csv.line(), "XMin/XMax/YMin/YMax are not all numbers");
      continue;
    }
    constexpr double kSlack = 1e-6;
    if (x0 < -kSlack || y0 < -kSlack || x1 > 1 + kSlack || y1 > 1 + kSlack || x1 < x0 || y1 < y0) {
      char buf[160];
      std::snprintf(buf, sizeof buf, "box XMin %g XMax %g YMin %g YMax %g is not inside [0, 1] with min <= max",
                    x0, x1, y0, y1);
      errors.report(csv_path, csv.line(), buf);
      continue;
    }
    x0 = std::clamp(x0, 0.0, 1.0), x1 = std::clamp(x1, 0.0, 1.0);
    y0 = std::clamp(y0, 0.0, 1.0), y1 = std::clamp(y1, 0.0, 1.0);
    // The reference's formula, in double: w = XMax - XMin, cx = XMin + w/2.
    const double w = x1 - x0, h = y1 - y0;
    const BoxKey key{it->second, {x0 + w / 2, y0 + h / 2, w, h}};
    auto [pos, fresh] = index.emplace(id, images.size());
    if (fresh) {
      images.push_back({id, {}, {}});
      seen.emplace_back();
    }
    if (!seen[pos->second].insert(key).second) {
      ++rep.duplicate_boxes;
      continue;
    }
    PendingImage& img = images[pos->second];
    img.labels += format_label_line(key.cls, key.v[0], key.v[1], key.v[2], key.v[3]);
    img.classes.push_back(it->second);
  }
  bar.update(csv.bytes_read());
  bar.finish();
  return images;
}

struct Placement {
  const PendingImage* image;
  fs::path from;  // the source image
};

// The images that can be placed: their source exists and is a whole image.
// The others are counted and listed in the report.
std::vector<Placement> plan_placements(const fs::path& src, const std::vector<PendingImage>& images,
                                       const OpenImagesOptions& opt, OpenImagesSplitReport& rep) {
  std::vector<Placement> plan;
  Progress bar(rep.split + ": checking images", static_cast<int64_t>(images.size()), "",
               opt.quiet ? nullptr : stderr);
  for (size_t i = 0; i < images.size(); ++i) {
    bar.update(static_cast<int64_t>(i));
    const PendingImage& img = images[i];
    fs::path from = find_image(src, rep.split, img.id);
    if (from.empty()) {
      ++rep.missing_images;
      rep.missing.push_back(img.id);
      continue;
    }
    // A truncated download would be decoded silently with grey rows: keep it out.
    if (const std::string why = check_image_file(from.string()); !why.empty()) {
      ++rep.corrupt_images;
      rep.corrupt.push_back(img.id + ": " + why);
      if (rep.corrupt_images <= opt.max_warnings && !opt.quiet)
        std::fprintf(stderr, "\nwarning: %s: %s (image skipped)\n", from.c_str(), why.c_str());
      continue;
    }
    plan.push_back({&img, std::move(from)});
  }
  bar.update(static_cast<int64_t>(images.size()));
  bar.finish();
  return plan;
}

void place_images(const std::vector<Placement>& plan, const fs::path& split_dir, const OpenImagesOptions& opt,
                  OpenImagesSplitReport& rep) {
  const fs::path img_dir = split_dir / "images", lbl_dir = split_dir / "labels";
  fs::create_directories(img_dir);
  fs::create_directories(lbl_dir);
  Progress bar(rep.split + ": placing images", static_cast<int64_t>(plan.size()), "", opt.quiet ? nullptr : stderr);
  for (size_t i = 0; i < plan.size(); ++i) {
    bar.update(static_cast<int64_t>(i));
    const PendingImage& img = *plan[i].image;
    switch (place_file(plan[i].from, img_dir / (img.id + ".jpg"), opt.place)) {
      case Placed::kExisting: ++rep.existing; break;
      case Placed::kLinked: ++rep.linked; break;
      case Placed::kCopied: ++rep.copied; break;
    }
    if (util::write_file_if_changed(lbl_dir / (img.id + ".txt"), img.labels)) ++rep.labels_written;
    else ++rep.labels_unchanged;
    ++rep.images;
    for (int c : img.classes) ++rep.per_class[static_cast<size_t>(c)];
    rep.boxes += static_cast<int64_t>(img.classes.size());
  }
  bar.update(static_cast<int64_t>(plan.size()));
  bar.finish();
}

// The lists of left-out images; a list of ours from an earlier run that is
// now empty goes.
void write_left_out_lists(ImportOutput& output, const OpenImagesSplitReport& rep) {
  for (const auto& [name, list] : {std::pair{"missing_images.txt", &rep.missing}, std::pair{"corrupt_images.txt", &rep.corrupt}}) {
    const std::string rel = rep.out_split + "/" + name;
    if (list->empty()) {
      output.release_file(rel);
      continue;
    }
    std::string text;
    for (const auto& line : *list) text.append(line).append(1, '\n');
    output.claim_file(rel);
    util::write_file_if_changed(output.dir() / rel, text);
  }
}

void write_split(const fs::path& src, ImportOutput& output, const std::vector<PendingImage>& images,
                 const OpenImagesOptions& opt, OpenImagesSplitReport& rep) {
  const std::vector<Placement> plan = plan_placements(src, images, opt, rep);
  std::vector<std::string> ids;
  ids.reserve(plan.size());
  for (const auto& p : plan) ids.push_back(p.image->id);
  output.claim_images(rep.out_split, ids);  // listed in the manifest before they exist
  place_images(plan, output.dir() / rep.out_split, opt, rep);
  output.settle_images(rep.out_split, ids);  // images of earlier runs not placed now go
  write_left_out_lists(output, rep);
}

// A name YAML 1.1 readers (PyYAML, hence ultralytics) would read as a bool,
// null or number when written plain; yaml-cpp quotes only what its own
// YAML 1.2 reader would misread.
bool needs_yaml11_quotes(const std::string& s) {
  static const std::unordered_set<std::string> kWords = {
      "y", "Y", "yes", "Yes", "YES", "n", "N", "no", "No", "NO", "true", "True", "TRUE", "false", "False", "FALSE",
      "on", "On", "ON", "off", "Off", "OFF", "~", "null", "Null", "NULL", ""};
  return kWords.count(s) > 0 || std::strchr("0123456789+-.", s[0]) != nullptr;
}

void emit_string(YAML::Emitter& y, const std::string& s) {
  if (needs_yaml11_quotes(s)) y << YAML::DoubleQuoted;
  y << s;
}

// data.yaml through yaml-cpp's emitter: any folder or class name (': ', ' #',
// quotes, unicode) is quoted as needed and reads back as itself.
std::string data_yaml_text(const fs::path& src, const fs::path& out, const std::vector<std::string>& names,
                           const std::vector<OpenImagesSplitReport>& splits) {
  YAML::Emitter y;
  y << YAML::Comment("YOLO dataset written by `auxft data openimages` from " + src.string() +
                     "\n(AuXFT 31-class remap, IsDepiction == 1 boxes dropped)");
  y << YAML::BeginMap << YAML::Key << "path" << YAML::Value;
  emit_string(y, fs::absolute(out).lexically_normal().string());
  for (const char* s : {"train", "val", "test"})
    for (const auto& r : splits)
      if (r.out_split == s) y << YAML::Key << s << YAML::Value << std::string(s) + "/images";
  y << YAML::Key << "names" << YAML::Value << YAML::BeginMap;
  for (size_t i = 0; i < names.size(); ++i) {
    y << YAML::Key << i << YAML::Value;
    emit_string(y, names[i]);
  }
  y << YAML::EndMap << YAML::EndMap;
  if (!y.good()) throw DataError((out / "data.yaml").string() + ": cannot emit YAML: " + y.GetLastError());
  return std::string(y.c_str()) + "\n";
}

}  // namespace

std::vector<std::pair<std::string, std::string>> read_class_descriptions(const std::string& path) {
  CsvReader csv(path);
  std::vector<std::pair<std::string, std::string>> out;
  std::vector<std::string> row;
  bool first = true;
  while (csv.next(row)) {
    if (first && row.size() >= 2 && row[0] == "LabelName" && row[1] == "DisplayName") {
      first = false;  // a header row (oidv6/v7 files have one, the v5 boxable file does not)
      continue;
    }
    first = false;
    if (row.size() != 2) data_error(path, csv.line(), "expected 2 fields LabelName,DisplayName, got " + std::to_string(row.size()));
    out.emplace_back(row[0], row[1]);
  }
  return out;
}

namespace {

struct SplitInput {
  std::string split, out_split, csv;
};

// The splits to import and their annotation CSVs; checked before anything is written.
std::vector<SplitInput> resolve_splits(const fs::path& src, const OpenImagesOptions& opt) {
  std::vector<SplitInput> out;
  for (std::string split : opt.splits) {
    if (split == "val") split = "validation";
    if (split != "train" && split != "validation" && split != "test")
      throw DataError("unknown split '" + split + "' (train, validation or test)");
    const std::string csv_path = find_annotations(src, split);
    if (csv_path.empty()) {
      if (opt.splits_given)
        data_error(opt.src, 0, "no annotation CSV for split '" + split + "' (e.g. " + split + "-annotations-bbox.csv)");
      continue;
    }
    out.push_back({split, out_split_name(split), csv_path});
  }
  if (out.empty()) data_error(opt.src, 0, "no annotation CSVs found (e.g. validation-annotations-bbox.csv)");
  return out;
}

ImportInputs import_inputs(const fs::path& src, const std::string& remap_path, const std::string& desc_path,
                           const std::vector<SplitInput>& splits) {
  ImportInputs in;
  in.src = fs::absolute(src).lexically_normal().string();
  in.remap_hash = ImportInputs::hash_file(remap_path);
  in.classes_hash = ImportInputs::hash_file(desc_path);
  for (const auto& s : splits) in.csvs.push_back(ImportInputs::csv_identity(s.out_split, s.csv));
  return in;
}

}  // namespace

OpenImagesReport import_openimages(const OpenImagesOptions& opt) {
  const fs::path src(opt.src), out(opt.out);
  std::error_code ec;
  if (!fs::is_directory(src, ec)) data_error(opt.src, 0, "OpenImages source folder does not exist");
  const std::string remap_path = opt.remap.empty() ? find_table(kRemapTableName) : opt.remap;
  const ClassRemap remap = ClassRemap::load(remap_path);
  const std::string desc_path = opt.classes.empty() ? find_descriptions(src, opt.splits) : opt.classes;
  if (desc_path.empty())
    data_error(opt.src, 0, "no class-descriptions CSV found (e.g. oidv6-class-descriptions.csv); pass --classes");

  // DisplayName -> MIDs, then MID -> target id via the remap table.
  std::unordered_map<std::string, std::vector<std::string>> mids_of;
  for (const auto& [mid, name] : read_class_descriptions(desc_path)) mids_of[name].push_back(mid);
  OpenImagesReport report;
  report.names = remap.names();
  std::unordered_map<std::string, int> mid_to_id;
  for (const auto& e : remap.entries()) {
    const auto it = mids_of.find(e.display_name);
    if (it == mids_of.end()) {
      report.remap_missing.push_back(e.display_name);
      continue;
    }
    if (it->second.size() > 1 && !opt.quiet)
      std::fprintf(stderr, "warning: %s: display name '%s' has %zu LabelNames; all are used\n",
                   desc_path.c_str(), e.display_name.c_str(), it->second.size());
    for (const auto& mid : it->second) mid_to_id[mid] = e.target_id;
  }
  if (mid_to_id.empty())
    data_error(desc_path, 0, "none of the remap table's display names occur in this class-descriptions file");
  if (!report.remap_missing.empty() && !opt.quiet) {
    std::fprintf(stderr, "note: %zu remap display names are not in %s:", report.remap_missing.size(),
                 desc_path.c_str());
    for (const auto& n : report.remap_missing) std::fprintf(stderr, " '%s'", n.c_str());
    std::fprintf(stderr, "\n");
  }

  const std::vector<SplitInput> splits = resolve_splits(src, opt);
  const ImportInputs inputs = import_inputs(src, remap_path, desc_path, splits);
  // Every CSV is read before the output is touched: a malformed row stops
  // the run with the output folder as it was.
  std::vector<std::vector<PendingImage>> pending;
  for (const auto& s : splits) {
    OpenImagesSplitReport& rep = report.splits.emplace_back();
    rep.split = s.split;
    rep.out_split = s.out_split;
    rep.csv = s.csv;
    rep.per_class.assign(static_cast<size_t>(remap.num_classes()), 0);
    pending.push_back(read_split_annotations(s.csv, mid_to_id, opt, rep));
  }
  ImportOutput output = ImportOutput::claim(out, inputs, opt.replace);
  for (size_t i = 0; i < splits.size(); ++i) {
    write_split(src, output, pending[i], opt, report.splits[i]);
    pending[i] = {};
  }
  report.data_yaml = (out / "data.yaml").string();
  output.claim_file("data.yaml");
  util::write_file_if_changed(report.data_yaml, data_yaml_text(src, out, report.names, report.splits));
  report.output_state = output_state_name(output.state());
  report.files_removed = output.files_removed();
  return report;
}

std::string format_report(const OpenImagesReport& r) {
  std::string s;
  char buf[256];
  std::snprintf(buf, sizeof buf, "%4s %-12s", "id", "class");
  s += buf;
  for (const auto& sp : r.splits) {
    std::snprintf(buf, sizeof buf, " %10s", sp.out_split.c_str());
    s += buf;
  }
  s += "\n";
  for (size_t c = 0; c < r.names.size(); ++c) {
    std::snprintf(buf, sizeof buf, "%4zu %-12s", c, r.names[c].c_str());
    s += buf;
    for (const auto& sp : r.splits) {
      std::snprintf(buf, sizeof buf, " %10lld", static_cast<long long>(sp.per_class[c]));
      s += buf;
    }
    s += "\n";
  }
  for (const auto& sp : r.splits) {
    std::snprintf(buf, sizeof buf,
                  "%s: %lld rows, %lld images, %lld boxes; dropped %lld IsDepiction, %lld duplicate, %lld bad rows; "
                  "%lld images missing, %lld corrupt; images %lld linked, %lld copied, %lld already there; "
                  "labels %lld written, %lld unchanged\n",
                  sp.out_split.c_str(), static_cast<long long>(sp.rows), static_cast<long long>(sp.images),
                  static_cast<long long>(sp.boxes), static_cast<long long>(sp.depiction_dropped),
                  static_cast<long long>(sp.duplicate_boxes), static_cast<long long>(sp.bad_rows),
                  static_cast<long long>(sp.missing_images), static_cast<long long>(sp.corrupt_images),
                  static_cast<long long>(sp.linked),
                  static_cast<long long>(sp.copied), static_cast<long long>(sp.existing),
                  static_cast<long long>(sp.labels_written), static_cast<long long>(sp.labels_unchanged));
    s += buf;
    if (sp.missing_images > 0) s += "  missing images listed in " + sp.out_split + "/missing_images.txt\n";
    if (sp.corrupt_images > 0) s += "  corrupt images listed in " + sp.out_split + "/corrupt_images.txt\n";
  }
  if (r.output_state == "resumed") s += "output: an earlier import of the same inputs, brought up to date";
  else if (r.output_state == "replaced") s += "output: an earlier import of other inputs, replaced";
  else s += "output: new";
  if (r.files_removed > 0) s += " (" + std::to_string(r.files_removed) + " files of earlier runs removed)";
  s += "\n";
  s += "dataset: " + r.data_yaml + "\n";
  return s;
}

}  // namespace auxft::datasets
