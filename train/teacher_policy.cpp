// The teacher and its augmentation policy (see train/teacher_policy.h).
#include "train/teacher_policy.h"

#include <cstdio>
#include <stdexcept>

#include "oracle/builtin_mirror.h"
#include "oracle/oracle_builtin.h"
#include "oracle/oracle_cache.h"

namespace auxft::train {
namespace {

// Every oracle of oracle::oracle_names() (built-in and DINOv2 ViT-S/14) works on 14x14 patches.
constexpr int64_t kOraclePatch = oracle::BuiltinOracle::kPatch;

bool given(const TrainOptions& o, const char* cli) { return !o.explicit_options || o.explicit_options->count(cli) > 0; }

// The reference's ultralytics training set (auxft.md 2.8): mosaic, RandomPerspective
// (degrees 0, translate 0.1, scale 0.5, shear 0, perspective 0), HSV, flip 0.5.
data::AugmentOptions reference_augmentation(const TrainOptions& opt) {
  data::AugmentOptions a;
  a.enabled = opt.augment;
  a.mosaic = opt.mosaic;
  a.random_perspective = true;
  a.degrees = 0, a.translate = 0.1, a.scale = 0.5, a.shear = 0, a.perspective = 0;
  a.hsv = true;
  a.fliplr = 0.5;
  return a;
}

// A cached target is that of the un-jittered, un-warped letterbox made with
// the cache's resize: only its exact mirror (built-in oracle) may be applied.
data::AugmentOptions cached_augmentation(const TrainOptions& opt, const oracle::CacheConfig& cache) {
  data::AugmentOptions a;
  // The loader resizes with INTER_LINEAR exactly when augmenting: as the cache's "linear".
  a.enabled = cache.resize == "linear";
  a.hsv = false;
  a.mosaic = 0;
  a.random_perspective = false;
  a.fliplr = opt.augment && oracle::has_exact_mirror(cache.oracle) ? 0.5 : 0.0;
  return a;
}

// "mosaic 1, perspective, HSV, flip" or "none".
std::string augment_list(const data::AugmentOptions& a) {
  std::string s;
  auto add = [&](const std::string& what) { s += (s.empty() ? "" : ", ") + what; };
  if (a.enabled) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", a.mosaic);
    const std::string p = buf;
    if (a.mosaic > 0) add("mosaic " + p + (p.find('.') == std::string::npos ? ".0" : ""));  // "mosaic 1.0"
    if (a.random_perspective) add("perspective");
    if (a.hsv) add("HSV");
    if (a.fliplr > 0) add("flip");
  }
  return s.empty() ? "none" : s;
}

std::string why_cached_allows(const TrainOptions& opt, const data::AugmentOptions& a) {
  if (!opt.augment) return " (--no-augment)";
  if (!a.enabled) return " (the cache was made with --resize eval: the training loader's resize differs when augmenting)";
  if (a.fliplr > 0)
    return " (the built-in oracle's map mirrors exactly; HSV, mosaic and perspective would not be exact for a cached "
           "target: drop --oracle-cache to compute the teacher online)";
  return " (HSV, flip, mosaic and perspective would not be exact for a cached target; use --oracle-online)";
}

}  // namespace

void resolve_teacher_options(TrainOptions& opt) {
  if (!opt.distill) return;
  if (!opt.oracle_cache.empty()) {
    if (opt.oracle_online)
      throw std::invalid_argument("train: --oracle-online computes the teacher on every batch; it excludes "
                                  "--oracle-cache " + opt.oracle_cache);
    const std::string cached = oracle::OracleCache::open(opt.oracle_cache).config().oracle.name;
    if (given(opt, "oracle") && opt.oracle != cached)
      throw std::invalid_argument("train: --oracle " + opt.oracle + ", but the oracle cache " + opt.oracle_cache +
                                  " holds " + cached + " targets: pass --oracle " + cached +
                                  ", or drop --oracle-cache to compute the teacher online");
    opt.oracle = cached;
    return;
  }
  if (opt.oracle != "builtin" && (!opt.oracle_online || opt.oracle_weights.empty()))
    throw std::invalid_argument(
        "train: --oracle " + opt.oracle + " without --oracle-cache runs DINOv2 on every augmented batch, which is "
        "slow (~200 GFLOP per 672x672 image): pass --oracle-online --oracle-weights W.safetensors to do so, or "
        "cache its targets once with `auxft cache-oracle --oracle " + opt.oracle + "` and pass --oracle-cache");
  if (opt.imgsz % kOraclePatch != 0)
    throw std::invalid_argument("train: --imgsz " + std::to_string(opt.imgsz) + " is not a multiple of the oracle patch " +
                                std::to_string(kOraclePatch) +
                                ": the online teacher needs whole patches (e.g. --imgsz 224 or 672)");
}

TeacherPlan plan_teacher(const TrainOptions& opt) {
  TeacherPlan p;
  if (!opt.distill) {
    p.augment = reference_augmentation(opt);
    p.line = "teacher: none (--no-distill); augment: " + augment_list(p.augment) + (opt.augment ? "" : " (--no-augment)");
  } else if (opt.oracle_cache.empty()) {
    p.mode = TeacherMode::online;
    p.oracle = opt.oracle;
    p.augment = reference_augmentation(opt);
    p.line = "teacher: " + opt.oracle + ", online on the augmented batch; augment: " + augment_list(p.augment) +
             (opt.augment ? "" : " (--no-augment)");
  } else {
    const oracle::CacheConfig cache = oracle::OracleCache::open(opt.oracle_cache).config();
    p.mode = TeacherMode::cached;
    p.oracle = cache.oracle.name;
    p.augment = cached_augmentation(opt, cache);
    p.line = "teacher: cached " + p.oracle + " (" + opt.oracle_cache + "); augment: " + augment_list(p.augment) +
             why_cached_allows(opt, p.augment);
  }
  return p;
}

std::shared_ptr<oracle::Oracle> make_online_teacher(const TrainOptions& opt) {
  if (!opt.distill || !opt.oracle_cache.empty()) return nullptr;
  return oracle::make_oracle(opt.oracle, opt.oracle_weights);
}

}  // namespace auxft::train
