// The paper's evaluation sets as the AuXFT release lays them out (auxft.md
// §5-6, ecosystem.md §4), with their episodes:
//
//   set        images (YOLO, fine ids)                  episodes
//   PerSeg     <root>/{images,labels}                   <root>/episodes.json, e % len
//   CORe50     <root>/train/{images,labels} (support    <root>/episodes_{S}shot.json, e % len
//   iCubWorld  and query both come from train/)
//   POD        support <root>/train, query <root>/<val folder>   random.seed(e), then per class of
//              (val, val_light, val_dark, val_crop [default],     <root>/class_to_images.json in file
//              val_crop_light, val_crop_dark)                     order random.sample(list, S)
//
// An episodes file is a JSON list of {"train": [file names], "val": [...]},
// matched by file name with extension; class_to_images.json maps a class to
// image stems (no extension). The coarse/fine names and the fine -> coarse
// idmap come from a meta yaml (coarse_names, fine_names, idmap): by default
// the project's data/tables/<set>.yaml, or <root>/data.yaml when that has
// an idmap (e.g. the synthetic POD set of `auxft data synth`).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "data/yolo_dataset.h"

namespace auxft::personalize {

enum class EvalSetKind { kPerSeg, kCORe50, kICubWorld, kPOD };
// "perseg", "core50", "icub" / "icubworld", "pod"; throws on anything else.
EvalSetKind parse_eval_set_kind(const std::string& name);
const char* eval_set_name(EvalSetKind kind);
// POD's query folder for --val_mode 0..5 (reference default 3 = val_crop).
const char* pod_val_folder(int val_mode);

struct EvalSetOptions {
  EvalSetKind kind = EvalSetKind::kPerSeg;
  std::string root;
  std::string meta;       // meta yaml; empty = see above
  int support = 1;        // shots S (CORe50, iCub, POD; PerSeg uses the file's)
  int val_mode = 3;       // POD query folder
  data::ScanOptions scan = {data::LabelOptions{}, false, true, "eval", {}};
};

struct Episode {
  std::vector<int64_t> support;  // indices into EvalSet::support_set()
  std::vector<int64_t> query;    // indices into EvalSet::query_set()
};

class EvalSet {
 public:
  // Scans the images and reads the episode file; throws DataError naming the
  // file on a missing folder or file, a bad JSON entry, or a listed image
  // that is not in the set.
  static EvalSet open(const EvalSetOptions& opt);

  EvalSetKind kind() const { return kind_; }
  const data::DataYaml& meta() const { return meta_; }
  std::shared_ptr<const data::YoloDataset> support_set() const { return support_; }
  std::shared_ptr<const data::YoloDataset> query_set() const { return query_; }
  // Episodes listed in the file (PerSeg, CORe50, iCub); 0 for POD, whose
  // episodes are drawn from the seed.
  int64_t episodes_in_file() const { return static_cast<int64_t>(file_episodes_.size()); }
  Episode episode(int64_t e) const;

  // A copy of ds with every fine label mapped to its coarse id (the
  // non-episodic "upper limit" and fine-tuning use coarse labels).
  std::shared_ptr<data::YoloDataset> with_coarse_labels(const data::YoloDataset& ds) const;

 private:
  EvalSetKind kind_ = EvalSetKind::kPerSeg;
  int support_shots_ = 1;
  data::DataYaml meta_;
  std::shared_ptr<const data::YoloDataset> support_, query_;
  std::vector<Episode> file_episodes_;
  // POD: class -> support-set indices of its images, in file order.
  std::vector<std::pair<std::string, std::vector<int64_t>>> class_images_;
};

}  // namespace auxft::personalize
