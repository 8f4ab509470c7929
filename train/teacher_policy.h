// Where the distillation targets come from and which training augmentations
// they allow (docs/train.md, "Teacher targets and augmentation"):
//   online  (no --oracle-cache): the oracle runs on the exact augmented batch
//           the student sees (TrainingModel::teacher), so every augmentation
//           of the reference is on: mosaic (--mosaic), RandomPerspective
//           (translate 0.1, scale 0.5), HSV, flip 0.5;
//   cached  (--oracle-cache DIR): the target of the un-augmented letterbox,
//           so only augmentations whose effect on it is exact: the flip for
//           the built-in oracle (oracle/builtin_mirror.h), nothing else;
//   none    (--no-distill): the online set, so base and distilled twins see
//           the same images.
#pragma once

#include <memory>
#include <string>

#include "data/transforms.h"
#include "oracle/oracle.h"
#include "train/train_options.h"

namespace auxft::train {

enum class TeacherMode { none, online, cached };

struct TeacherPlan {
  TeacherMode mode = TeacherMode::none;
  std::string oracle;            // the teacher's name ("" without distillation)
  data::AugmentOptions augment;  // the training loader's augmentation
  std::string line;              // "teacher: ...; augment: ..." as `auxft train` prints it
};

// Checks the teacher options of a run and sets opt.oracle to the cache's
// oracle when --oracle was not given with --oracle-cache. Throws
// std::invalid_argument naming the option when --oracle differs from the
// cache's oracle, when --oracle-online comes with --oracle-cache, when an
// online DINOv2 teacher lacks --oracle-online or --oracle-weights, or when an
// online teacher's --imgsz is not a multiple of the oracle patch (14);
// oracle::CacheError when the cache cannot be opened.
void resolve_teacher_options(TrainOptions& opt);

// The plan for resolved options (reads the cache's manifest in cached mode).
TeacherPlan plan_teacher(const TrainOptions& opt);

// The oracle that TrainingModel runs on every batch: null unless distilling
// without a cache.
std::shared_ptr<oracle::Oracle> make_online_teacher(const TrainOptions& opt);

}  // namespace auxft::train
