#include "personalize/eval_sets.h"

#include <nlohmann/json.hpp>

#include <stdexcept>

#include "personalize/py_random.h"
#include "datasets/remap.h"

namespace auxft::personalize {

using data::data_error;
using data::DataYaml;
using data::read_text_file;
using data::ScanOptions;
using datasets::find_table;
using data::YoloDataset;
namespace fs = std::filesystem;

EvalSetKind parse_eval_set_kind(const std::string& name) {
  if (name == "perseg") return EvalSetKind::kPerSeg;
  if (name == "core50") return EvalSetKind::kCORe50;
  if (name == "icub" || name == "icubworld") return EvalSetKind::kICubWorld;
  if (name == "pod") return EvalSetKind::kPOD;
  throw std::invalid_argument("unknown evaluation set '" + name + "' (perseg, core50, icub, pod)");
}

const char* eval_set_name(EvalSetKind kind) {
  switch (kind) {
    case EvalSetKind::kPerSeg: return "perseg";
    case EvalSetKind::kCORe50: return "core50";
    case EvalSetKind::kICubWorld: return "icubworld";
    case EvalSetKind::kPOD: return "pod";
  }
  return "?";
}

const char* pod_val_folder(int val_mode) {
  static const char* kFolders[] = {"val", "val_light", "val_dark", "val_crop", "val_crop_light", "val_crop_dark"};
  if (val_mode < 0 || val_mode > 5) throw std::invalid_argument("POD val_mode must be 0..5, got " + std::to_string(val_mode));
  return kFolders[val_mode];
}

namespace {

nlohmann::json read_json(const fs::path& path) {
  try {
    return nlohmann::json::parse(read_text_file(path));
  } catch (const nlohmann::json::parse_error& e) {
    data_error(path.string(), 0, std::string("bad JSON: ") + e.what());
  }
}

DataYaml load_meta(const EvalSetOptions& opt) {
  if (!opt.meta.empty()) return DataYaml::load(opt.meta);
  const fs::path local = fs::path(opt.root) / "data.yaml";
  std::error_code ec;
  if (fs::is_regular_file(local, ec)) {
    DataYaml y = DataYaml::load(local.string());
    if (!y.idmap.empty()) return y;
  }
  return DataYaml::load(find_table(std::string(eval_set_name(opt.kind)) + ".yaml"));
}

std::vector<int64_t> lookup_names(const YoloDataset& ds, const nlohmann::json& names, bool by_stem,
                                  const std::string& file, const std::string& what) {
  if (!names.is_array()) data_error(file, 0, what + " is not a list of file names");
  std::vector<int64_t> out;
  for (const auto& n : names) {
    if (!n.is_string()) data_error(file, 0, what + " holds a non-string entry");
    const std::string name = n.get<std::string>();
    const int64_t i = ds.find_by_filename(fs::path(name).filename().string(), by_stem);
    if (i < 0) data_error(file, 0, what + ": image '" + name + "' is not in the image folder");
    out.push_back(i);
  }
  return out;
}

std::shared_ptr<const YoloDataset> scan_folder(const fs::path& dir, const DataYaml& meta, const ScanOptions& so) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) data_error(dir.string(), 0, "evaluation image folder does not exist");
  // The images/ subfolder when present, so labels/ is not searched for images.
  const fs::path images = fs::is_directory(dir / "images", ec) ? dir / "images" : dir;
  const std::vector<std::string>& names = meta.fine_names.empty() ? meta.names : meta.fine_names;
  return std::make_shared<const YoloDataset>(YoloDataset::scan({images}, names, so));
}

}  // namespace

EvalSet EvalSet::open(const EvalSetOptions& opt) {
  EvalSet s;
  s.kind_ = opt.kind;
  s.support_shots_ = opt.support;
  s.meta_ = load_meta(opt);
  if (s.meta_.idmap.empty()) data_error(s.meta_.file, 0, "the meta yaml has no idmap (fine id -> coarse id)");
  const fs::path root(opt.root);
  if (opt.support < 1) throw std::invalid_argument("support shots must be >= 1");

  if (opt.kind == EvalSetKind::kPOD) {
    s.support_ = scan_folder(root / "train", s.meta_, opt.scan);
    s.query_ = scan_folder(root / pod_val_folder(opt.val_mode), s.meta_, opt.scan);
    const fs::path c2i = root / "class_to_images.json";
    const nlohmann::ordered_json j = nlohmann::ordered_json::parse(read_text_file(c2i), nullptr, false);
    if (j.is_discarded() || !j.is_object()) data_error(c2i.string(), 0, "expected a JSON object class -> [image stems]");
    for (const auto& [cls, stems] : j.items())
      s.class_images_.emplace_back(cls, lookup_names(*s.support_, stems, true, c2i.string(), "class '" + cls + "'"));
    return s;
  }

  const fs::path folder = opt.kind == EvalSetKind::kPerSeg ? root : root / "train";
  s.support_ = scan_folder(folder, s.meta_, opt.scan);
  s.query_ = s.support_;  // support and query come from the same folder
  const fs::path ep = opt.kind == EvalSetKind::kPerSeg ? root / "episodes.json"
                                                       : root / ("episodes_" + std::to_string(opt.support) + "shot.json");
  const nlohmann::json j = read_json(ep);
  if (!j.is_array() || j.empty()) data_error(ep.string(), 0, "expected a non-empty list of {\"train\": [...], \"val\": [...]}");
  for (size_t e = 0; e < j.size(); ++e) {
    const auto& item = j[e];
    const std::string what = "episode " + std::to_string(e);
    if (!item.is_object() || !item.contains("train") || !item.contains("val"))
      data_error(ep.string(), 0, what + " lacks \"train\" or \"val\"");
    s.file_episodes_.push_back({lookup_names(*s.support_, item["train"], false, ep.string(), what + " train"),
                                lookup_names(*s.query_, item["val"], false, ep.string(), what + " val")});
  }
  return s;
}

Episode EvalSet::episode(int64_t e) const {
  if (e < 0) throw std::invalid_argument("episode index must be >= 0");
  if (kind_ != EvalSetKind::kPOD) return file_episodes_[static_cast<size_t>(e) % file_episodes_.size()];
  // The reference: random.seed(e); per class in file order, random.sample(
  // list, S) when S <= len(list), else the whole list. Queries: the whole
  // val folder, the same for every episode.
  Episode ep;
  PyRandom rng(static_cast<uint64_t>(e));
  const size_t S = static_cast<size_t>(support_shots_);
  for (const auto& [cls, images] : class_images_) {
    if (S <= images.size()) {
      for (size_t pos : rng.sample(images.size(), S)) ep.support.push_back(images[pos]);
    } else {
      ep.support.insert(ep.support.end(), images.begin(), images.end());
    }
  }
  ep.query.resize(query_->size());
  for (size_t i = 0; i < ep.query.size(); ++i) ep.query[i] = static_cast<int64_t>(i);
  return ep;
}

std::shared_ptr<YoloDataset> EvalSet::with_coarse_labels(const YoloDataset& ds) const {
  auto copy = std::make_shared<YoloDataset>(ds);
  copy->remap_classes(meta_.idmap_vector(), meta_.coarse_names);
  return copy;
}

}  // namespace auxft::personalize
