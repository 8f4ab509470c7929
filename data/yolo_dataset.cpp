#include "data/yolo_dataset.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <climits>
#include <cstdio>
#include <set>
#include <sstream>

#include "data/image_check.h"
#include "data/names.h"
#include "util/printable.h"
#include "util/progress.h"

namespace auxft::data {

namespace {

// `idmap:` {fine_id: coarse_id}, checked entry by entry so that
// idmap_vector() and the remapping can index by it: a key is a fine class id
// in [0, n_fine) and appears once; a value is a coarse id in [0, n_coarse)
// (n_coarse 0 = no coarse_names: any id in int range).
std::map<int, int> parse_idmap(const std::string& file, const YAML::Node& node, int64_t n_fine, int64_t n_coarse) {
  std::map<int, int> idmap;
  if (!node) return idmap;
  if (!node.IsMap()) data_error(file, node.Mark().line + 1, "'idmap' must be a dict fine_id: coarse_id");
  const int64_t coarse_end = n_coarse > 0 ? n_coarse : INT_MAX;
  std::map<int, int64_t> line_of;
  for (const auto& kv : node) {
    const int64_t line = kv.first.Mark().line + 1;
    long long fine = 0, coarse = 0;  // wider than int: 2147483648 is out of range, not wrapped
    if (!YAML::convert<long long>::decode(kv.first, fine))
      data_error(file, line, "idmap: fine id '" + kv.first.Scalar() + "' is not an integer");
    const std::string entry = "idmap " + std::to_string(fine) + " -> ";
    if (!YAML::convert<long long>::decode(kv.second, coarse))
      data_error(file, line, entry + "'" + kv.second.Scalar() + "': the coarse id is not an integer");
    if (fine < 0 || fine >= n_fine)
      data_error(file, line, entry + std::to_string(coarse) + ": fine id " + std::to_string(fine) + " is not in [0, " +
                                 std::to_string(n_fine) + ")");
    if (coarse < 0 || coarse >= coarse_end)
      data_error(file, line, entry + std::to_string(coarse) + " is not a coarse id in [0, " + std::to_string(coarse_end) + ")");
    const auto [it, fresh] = line_of.emplace(static_cast<int>(fine), line);
    if (!fresh)
      data_error(file, line, "idmap: fine id " + std::to_string(fine) + " appears twice (first on line " +
                                 std::to_string(it->second) + ")");
    idmap[static_cast<int>(fine)] = static_cast<int>(coarse);
  }
  return idmap;
}

std::vector<fs::path> parse_sources(const std::string& file, const YAML::Node& node, const fs::path& root,
                                    bool allow_outside_root) {
  std::vector<fs::path> out;
  auto add = [&](const YAML::Node& n) {
    const fs::path p(n.as<std::string>());
    const fs::path full = (p.is_absolute() ? p : root / p).lexically_normal();
    if (!allow_outside_root && !is_inside_root(root, full))
      data_error(file, n.Mark().line + 1, "split path '" + util::printable(p.string()) +
                                              "' is outside the dataset root " + util::printable(root.string()) +
                                              " (use --allow-outside-root to allow it)");
    out.push_back(full);
  };
  if (node.IsSequence())
    for (const auto& n : node) add(n);
  else if (node.IsScalar())
    add(node);
  else
    data_error(file, node.Mark().line + 1, "a split must be a path or a list of paths");
  return out;
}

// The image files of one source: folder, list file or single image.
std::vector<fs::path> images_of_source(const fs::path& src, const fs::path& root) {
  std::error_code ec;
  if (fs::is_directory(src, ec)) return list_images(src);
  if (!fs::exists(src, ec)) data_error(src.string(), 0, "dataset source does not exist");
  if (is_image_file(src)) return {src};
  if (src.extension() == ".txt") {
    std::vector<fs::path> out;
    std::istringstream in(read_text_file(src));
    std::string line;
    int64_t line_no = 0;
    while (std::getline(in, line)) {
      ++line_no;
      while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
      if (line.empty()) continue;
      fs::path p(line);
      if (!p.is_absolute()) p = (src.parent_path() / p).lexically_normal();
      if (!root.empty() && !is_inside_root(root, fs::absolute(p).lexically_normal()))
        data_error(src.string(), line_no, "image path '" + util::printable(line) + "' is outside the dataset root " +
                                              util::printable(root.string()) + " (use --allow-outside-root to allow it)");
      if (!is_image_file(p)) data_error(src.string(), line_no, "'" + util::printable(line) + "' is not an image file name");
      out.push_back(p);
    }
    return out;
  }
  data_error(src.string(), 0, "dataset source must be a folder, a .txt image list or an image");
}

}  // namespace

bool is_inside_root(const fs::path& root, const fs::path& p) {
  auto r = root.begin(), q = p.begin();
  for (; r != root.end(); ++r, ++q) {
    if (r->empty()) continue;  // the trailing "" of "ds/"
    if (q == p.end() || *r != *q) return false;
  }
  return true;
}

DataYaml DataYaml::load(const std::string& path, const DataYamlOptions& opt) {
  DataYaml d;
  d.file = path;
  d.allow_outside_root = opt.allow_outside_root;
  check_yaml_size(path);
  YAML::Node y;
  try {
    y = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    data_error(path, 0, "cannot open dataset yaml");
  } catch (const YAML::Exception& e) {
    data_error(path, e.mark.line + 1, std::string("YAML syntax error: ") + e.msg);
  }
  if (!y.IsMap()) data_error(path, 0, "dataset yaml must be a mapping");
  try {
    const fs::path dir = fs::absolute(path).parent_path();
    d.root = dir;
    if (y["path"] && !y["path"].IsNull()) {
      const fs::path p(y["path"].as<std::string>());
      d.root = (p.is_absolute() ? p : dir / p).lexically_normal();
      if (d.root.filename().empty() && d.root.has_parent_path()) d.root = d.root.parent_path();  // "ds/." -> "ds"
    }
    for (const char* s : {"train", "val", "test"})
      if (y[s] && !y[s].IsNull()) d.splits[s] = parse_sources(path, y[s], d.root, opt.allow_outside_root);
    d.names = parse_names(y["names"], path, "names");
    d.coarse_names = parse_names(y["coarse_names"], path, "coarse_names");
    d.fine_names = parse_names(y["fine_names"], path, "fine_names");
    if (d.names.empty() && !d.fine_names.empty()) d.names = d.fine_names;  // as the reference loaders do
  } catch (const YAML::Exception& e) {
    data_error(path, e.mark.line + 1, std::string("bad value: ") + e.msg);
  }
  if (d.names.empty()) data_error(path, 0, "missing 'names'");
  d.idmap = parse_idmap(path, y["idmap"], static_cast<int64_t>(d.fine_class_count()),
                        static_cast<int64_t>(d.coarse_names.size()));
  return d;
}

bool DataYaml::has_split(const std::string& split) const { return splits.count(split) > 0; }

const std::vector<fs::path>& DataYaml::split(const std::string& name) const {
  const auto it = splits.find(name);
  if (it == splits.end()) data_error(file, 0, "no '" + name + "' split");
  return it->second;
}

size_t DataYaml::fine_class_count() const { return fine_names.empty() ? names.size() : fine_names.size(); }

std::vector<int> DataYaml::idmap_vector() const {
  std::vector<int> v(fine_class_count(), -1);
  for (const auto& [f, c] : idmap) {
    // load() checked every key; a DataYaml filled in by hand may not have been.
    if (f < 0 || static_cast<size_t>(f) >= v.size())
      data_error(file, 0, "idmap " + std::to_string(f) + " -> " + std::to_string(c) + ": fine id " + std::to_string(f) +
                              " is not in [0, " + std::to_string(v.size()) + ")");
    v[static_cast<size_t>(f)] = c;
  }
  return v;
}

std::vector<int> DataYaml::valid_coarse() const {
  std::set<int> s;
  for (const auto& [f, c] : idmap) s.insert(c);
  return {s.begin(), s.end()};
}

YoloDataset YoloDataset::scan(const std::vector<fs::path>& sources, std::vector<std::string> names,
                              const ScanOptions& opt) {
  YoloDataset ds;
  ds.names_ = std::move(names);
  std::vector<fs::path> images;
  for (const auto& src : sources) {
    auto part = images_of_source(src, opt.root);
    images.insert(images.end(), part.begin(), part.end());
  }
  LabelOptions lo = opt.labels;
  if (lo.num_classes <= 0 && !ds.names_.empty()) lo.num_classes = static_cast<int>(ds.names_.size());
  Progress bar(opt.prefix + ": scanning", static_cast<int64_t>(images.size()), "", opt.quiet ? nullptr : stderr);
  for (size_t i = 0; i < images.size(); ++i) {
    bar.update(static_cast<int64_t>(i));
    Sample s;
    s.image = images[i].string();
    s.label = label_path_for(images[i]).string();
    if (opt.verify_images) {
      const std::string why = check_image_file(s.image);
      if (!why.empty()) {
        ds.corrupt_.push_back(s.image + ": " + why);
        if (!opt.quiet) std::fprintf(stderr, "warning: %s: %s (image skipped)\n", s.image.c_str(), why.c_str());
        continue;
      }
    }
    s.boxes = read_label_file(s.label, lo, ds.stats_);
    ds.samples_.push_back(std::move(s));
  }
  bar.update(static_cast<int64_t>(images.size()));
  bar.finish();
  ds.build_index();
  if (!opt.quiet) std::fprintf(stderr, "%s: %s\n", opt.prefix.c_str(), ds.summary().c_str());
  return ds;
}

YoloDataset YoloDataset::from_yaml(const DataYaml& yaml, const std::string& split, const ScanOptions& opt) {
  ScanOptions o = opt;
  if (o.prefix == "data") o.prefix = split;
  if (!yaml.allow_outside_root && o.root.empty()) o.root = yaml.root;
  return scan(yaml.split(split), yaml.names, o);
}

void YoloDataset::build_index() {
  by_name_.clear();
  by_stem_.clear();
  for (size_t i = 0; i < samples_.size(); ++i) {
    const fs::path p(samples_[i].image);
    by_name_.emplace(p.filename().string(), static_cast<int64_t>(i));
    by_stem_.emplace(p.stem().string(), static_cast<int64_t>(i));
  }
}

int64_t YoloDataset::find_by_filename(const std::string& name, bool match_stem) const {
  const auto& m = match_stem ? by_stem_ : by_name_;
  const auto it = m.find(name);
  return it == m.end() ? -1 : it->second;
}

std::vector<int64_t> YoloDataset::class_counts() const {
  size_t n = names_.size();
  for (const auto& s : samples_)
    for (const auto& b : s.boxes) n = std::max(n, static_cast<size_t>(b.cls) + 1);
  std::vector<int64_t> counts(n, 0);
  for (const auto& s : samples_)
    for (const auto& b : s.boxes) ++counts[static_cast<size_t>(b.cls)];
  return counts;
}

void YoloDataset::remap_classes(const std::vector<int>& map, std::vector<std::string> new_names) {
  for (auto& s : samples_)
    for (auto& b : s.boxes) {
      if (b.cls < 0 || b.cls >= static_cast<int>(map.size()) || map[static_cast<size_t>(b.cls)] < 0)
        data_error(s.label, 0, "class " + std::to_string(b.cls) + " has no entry in the class map (idmap)");
      b.cls = map[static_cast<size_t>(b.cls)];
    }
  names_ = std::move(new_names);
}

std::string YoloDataset::summary() const {
  int64_t backgrounds = 0;
  for (const auto& s : samples_) backgrounds += s.boxes.empty() ? 1 : 0;
  std::string out = std::to_string(samples_.size()) + " images, " + std::to_string(backgrounds) +
                    " backgrounds, " + std::to_string(corrupt_.size()) + " corrupt, " +
                    std::to_string(stats_.boxes) + " boxes";
  if (stats_.duplicates) out += ", " + std::to_string(stats_.duplicates) + " duplicate rows dropped";
  if (stats_.bad_lines) out += ", " + std::to_string(stats_.bad_lines) + " bad label lines skipped";
  return out;
}

}  // namespace auxft::data
