// The teacher's targets (issue 11 item 2, train/teacher_policy.h): online, the
// target the trainer distils towards for an augmented batch is the built-in
// oracle of exactly that batch (mosaic, perspective, HSV and flip on); cached,
// only augmentations exact for the cached target are on (a DINOv2 cache gets
// the plain letterbox and the cache entry); and the option errors.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include <filesystem>
#include <set>

#include "core/ops/ops.h"
#include "data/image.h"
#include "data/transforms.h"
#include "oracle/oracle_builtin.h"
#include "oracle/oracle_cache.h"
#include "tests/train/train_fixture.h"
#include "train/batch_source.h"
#include "train/teacher_policy.h"
#include "train/trainer.h"

namespace auxft::train {
namespace {

namespace fs = std::filesystem;
using testing::small_run;

// The plain (un-augmented) canvas the loader makes of an image, as the cache's "linear" resize.
Tensor plain_canvas(const std::string& path, int imgsz) {
  data::Letterbox lb;
  const cv::Mat c = data::letterbox_square(data::resize_long_side(data::read_image(path), imgsz, true), imgsz, lb);
  return data::image_to_tensor(c);  // [1, 3, S, S]
}

// Row i of a [B, ...] tensor as values.
std::vector<double> row(const Tensor& t, int64_t i) {
  const std::vector<double> v = t.to_vector();
  const size_t n = v.size() / static_cast<size_t>(t.size(0));
  return std::vector<double>(v.begin() + static_cast<std::ptrdiff_t>(i * n), v.begin() + static_cast<std::ptrdiff_t>((i + 1) * n));
}

TEST(OnlineOracle, TrainerTargetIsTheBuiltinOracleOfTheAugmentedBatch) {
  const auto& f = testing::trainer_fixture(8);
  TrainOptions o = small_run(f, "online_targets");
  o.oracle_cache.clear();  // online: the default teacher, builtin
  o.batch = 4;
  o.epochs = 1;
  o.max_batches = 2;
  o.ema = "none";
  struct Seen {
    Tensor images, targets;
    bool training;
  };
  std::vector<Seen> seen;
  TrainHooks hooks;
  hooks.on_oracle_targets = [&](const Tensor& images, const Tensor& targets, bool training) {
    seen.push_back({images.contiguous_copy(), targets.contiguous_copy(), training});
  };
  train(o, hooks);
  const data::AugmentOptions aug = plan_teacher(o).augment;
  ASSERT_TRUE(aug.enabled && aug.mosaic == 1.0 && aug.random_perspective && aug.hsv && aug.fliplr == 0.5);

  // Every plain canvas of the data set and its mirror: an augmented image is none of them.
  std::set<std::vector<double>> plain;
  for (const auto& e : fs::directory_iterator(f.dir / "data" / "images")) {
    const Tensor c = plain_canvas(e.path().string(), f.imgsz);
    plain.insert(c.to_vector());
    plain.insert(data::hflip_target(c).to_vector());
  }
  oracle::BuiltinOracle reference;
  int training_batches = 0, validation_batches = 0, augmented_rows = 0;
  for (const Seen& s : seen) {
    ASSERT_EQ(s.targets.dtype(), DType::f32);
    EXPECT_EQ(s.targets.to_vector(), reference.compute(s.images).to_vector()) << "batch of " << s.images.size(0);
    (s.training ? training_batches : validation_batches) += 1;
    for (int64_t i = 0; i < s.images.size(0); ++i) {
      const bool is_plain = plain.count(row(s.images, i)) > 0;
      if (s.training) augmented_rows += !is_plain;
      else EXPECT_TRUE(is_plain) << "validation images are not augmented";
    }
  }
  EXPECT_EQ(training_batches, 2);
  EXPECT_EQ(validation_batches, 2);  // 8 validation images in batches of 4
  EXPECT_EQ(augmented_rows, 8);      // every training image was changed (mosaic always, p = 1)
}

// An oracle that calls itself DINOv2 (cheap: the built-in features), to make
// a cache whose targets have no exact mirror.
class FakeDino : public oracle::Oracle {
 public:
  FakeDino() {
    info_ = builtin_.info();
    info_.name = "dinov2-vits14";
    info_.weights_hash = "sha256:fake-dinov2";
  }
  const oracle::OracleInfo& info() const override { return info_; }
  Tensor compute(const Tensor& images) override { return builtin_.compute(images); }

 private:
  oracle::BuiltinOracle builtin_;
  oracle::OracleInfo info_;
};

std::string fake_dino_cache(const testing::TrainerFixture& f) {
  const fs::path dir = f.dir / "fake_dino_cache";
  if (fs::exists(dir / "manifest.json")) return dir.string();
  FakeDino dino;
  oracle::CacheConfig cfg;
  cfg.oracle = dino.info();
  cfg.imgsz = f.imgsz;
  oracle::CacheWriteOptions wo;
  wo.progress = false;
  wo.data_yaml = f.yaml;
  wo.splits = {"train"};
  std::string root;
  const auto images = oracle::plan_cache_images(f.yaml, {"train"}, &root);
  wo.data_root = root;
  oracle::write_oracle_cache(dir.string(), cfg, images, dino, wo);
  return dir.string();
}

// As the CLI passes them: only the options named were given.
TrainOptions cli_options(const testing::TrainerFixture& f, std::set<std::string> given) {
  TrainOptions o = small_run(f, "policy");
  o.explicit_options = std::move(given);
  return o;
}

TEST(OnlineOracle, DinoCacheServesThePlainLetterboxAndTheCacheEntry) {
  const auto& f = testing::trainer_fixture(8);
  TrainOptions o = cli_options(f, {"data", "oracle-cache"});
  o.oracle_cache = fake_dino_cache(f);
  resolve_teacher_options(o);
  EXPECT_EQ(o.oracle, "dinov2-vits14");  // from the cache
  const TeacherPlan plan = plan_teacher(o);
  EXPECT_EQ(plan.mode, TeacherMode::cached);
  EXPECT_EQ(plan.augment.fliplr, 0.0);
  EXPECT_FALSE(plan.augment.hsv);
  EXPECT_EQ(plan.augment.mosaic, 0.0);
  EXPECT_FALSE(plan.augment.random_perspective);
  EXPECT_NE(plan.line.find("teacher: cached dinov2-vits14 (" + o.oracle_cache + "); augment: none"), std::string::npos)
      << plan.line;
  EXPECT_NE(plan.line.find("--oracle-online"), std::string::npos) << plan.line;

  const oracle::OracleCache cache = oracle::OracleCache::open(o.oracle_cache);
  auto src = make_batch_source(o, "train", true);
  int rows = 0;
  for (int64_t epoch = 0; epoch < 3; ++epoch) {  // 24 draws: with a flip of p = 0.5 one would show
    src->start_epoch(epoch);
    TrainBatch b;
    while (src->next(b))
      for (int64_t i = 0; i < b.images.size(0); ++i, ++rows) {
        const std::string& path = b.paths[static_cast<size_t>(i)];
        EXPECT_EQ(row(b.images, i), plain_canvas(path, f.imgsz).to_vector()) << path;
        EXPECT_EQ(row(b.oracle, i), cache.get(path).to_vector()) << path;
      }
  }
  EXPECT_EQ(rows, 24);
}

TEST(OnlineOracle, BuiltinCacheAllowsTheFlipOnly) {
  const auto& f = testing::trainer_fixture(8);
  TrainOptions o = cli_options(f, {"data", "oracle-cache"});
  resolve_teacher_options(o);
  const TeacherPlan plan = plan_teacher(o);
  EXPECT_EQ(plan.mode, TeacherMode::cached);
  EXPECT_EQ(plan.oracle, "builtin");
  EXPECT_TRUE(plan.augment.enabled);
  EXPECT_EQ(plan.augment.fliplr, 0.5);
  EXPECT_FALSE(plan.augment.hsv);
  EXPECT_EQ(plan.augment.mosaic, 0.0);
  EXPECT_FALSE(plan.augment.random_perspective);
  EXPECT_NE(plan.line.find("augment: flip (the built-in oracle's map mirrors exactly"), std::string::npos) << plan.line;
}

TEST(OnlineOracle, OnlineAndNoDistillUseTheReferenceAugmentation) {
  const auto& f = testing::trainer_fixture(8);
  TrainOptions o = cli_options(f, {"data"});
  o.oracle_cache.clear();
  o.mosaic = 0.25;
  resolve_teacher_options(o);
  TeacherPlan plan = plan_teacher(o);
  EXPECT_EQ(plan.mode, TeacherMode::online);
  EXPECT_EQ(plan.line, "teacher: builtin, online on the augmented batch; augment: mosaic 0.25, perspective, HSV, flip");
  EXPECT_EQ(plan.augment.translate, 0.1);
  EXPECT_EQ(plan.augment.scale, 0.5);
  EXPECT_EQ(plan.augment.degrees, 0.0);
  o.distill = false;
  plan = plan_teacher(o);
  EXPECT_EQ(plan.mode, TeacherMode::none);
  EXPECT_EQ(plan.line, "teacher: none (--no-distill); augment: mosaic 0.25, perspective, HSV, flip");
  EXPECT_EQ(make_online_teacher(o), nullptr);
  o.augment = false;
  EXPECT_EQ(plan_teacher(o).line, "teacher: none (--no-distill); augment: none (--no-augment)");
}

std::string resolve_error(TrainOptions o) {
  try {
    resolve_teacher_options(o);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(OnlineOracle, OptionErrors) {
  const auto& f = testing::trainer_fixture(8);
  TrainOptions o = cli_options(f, {"data", "oracle"});
  o.oracle_cache.clear();
  o.oracle = "dinov2-vits14";
  const std::string slow = resolve_error(o);
  EXPECT_NE(slow.find("--oracle dinov2-vits14 without --oracle-cache"), std::string::npos) << slow;
  EXPECT_NE(slow.find("~200 GFLOP per 672x672 image"), std::string::npos) << slow;
  EXPECT_NE(slow.find("--oracle-online --oracle-weights"), std::string::npos) << slow;
  o.oracle_online = true;  // still no weights
  EXPECT_EQ(resolve_error(o), slow);

  TrainOptions odd = cli_options(f, {"data", "imgsz"});
  odd.oracle_cache.clear();
  odd.imgsz = 640;
  EXPECT_EQ(resolve_error(odd), "train: --imgsz 640 is not a multiple of the oracle patch 14: the online teacher "
                                "needs whole patches (e.g. --imgsz 224 or 672)");

  TrainOptions mismatch = cli_options(f, {"data", "oracle", "oracle-cache"});
  mismatch.oracle_cache = fake_dino_cache(f);
  mismatch.oracle = "builtin";
  EXPECT_EQ(resolve_error(mismatch), "train: --oracle builtin, but the oracle cache " + mismatch.oracle_cache +
                                         " holds dinov2-vits14 targets: pass --oracle dinov2-vits14, or drop "
                                         "--oracle-cache to compute the teacher online");

  TrainOptions both = cli_options(f, {"data", "oracle-online", "oracle-cache"});
  both.oracle_online = true;
  const std::string excl = resolve_error(both);
  EXPECT_NE(excl.find("--oracle-online"), std::string::npos) << excl;
  EXPECT_NE(excl.find("excludes --oracle-cache " + f.cache), std::string::npos) << excl;

  // train() makes the same checks before building anything.
  TrainOptions api = small_run(f, "dino_online");
  api.oracle_cache.clear();
  api.oracle = "dinov2-vits14";
  try {
    train(api);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()), slow);
  }
}

TEST(OnlineOracle, ResumeKeepsTheTeacher) {
  const auto& f = testing::trainer_fixture(8);
  const fs::path run = auxft::testing::process_temp_dir("online_oracle_resume");
  fs::create_directories(run);
  TrainOptions first = small_run(f, "resume_teacher");
  first.oracle_cache.clear();
  first.out = run.string();
  write_args_yaml((run / "args.yaml").string(), first);
  TrainOptions given;
  given.out = run.string();
  given.resume = true;
  given.oracle_cache = f.cache;  // now asks for the cached teacher
  given.explicit_options = std::set<std::string>{"out", "resume", "oracle-cache"};
  try {
    resume_options(given);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("--oracle-cache: '' -> "), std::string::npos) << e.what();
  }
  given.oracle_cache.clear();
  given.mosaic = 0.5;
  given.explicit_options = std::set<std::string>{"out", "resume", "mosaic"};
  try {
    resume_options(given);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("--mosaic: 1 -> 0.5"), std::string::npos) << e.what();
  }
  given.explicit_options = std::set<std::string>{"out", "resume"};
  const TrainOptions back = resume_options(given);
  EXPECT_EQ(back.oracle, "builtin");
  EXPECT_EQ(back.oracle_cache, "");
  EXPECT_EQ(back.mosaic, 1.0);
  EXPECT_FALSE(back.oracle_online);
}

}  // namespace
}  // namespace auxft::train
