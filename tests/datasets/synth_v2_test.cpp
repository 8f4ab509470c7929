// World v2 of the synthetic benchmark (docs/data.md §4.1): the invariants of
// its design rule, measured on rendered pixels and written files.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <set>
#include <sstream>
#include <stdexcept>

#include "data/yolo_dataset.h"
#include "datasets/openimages.h"
#include "datasets/synth.h"
#include "datasets/synth_objects.h"
#include "datasets/synth_util.h"
#include "datasets/synth_world_v2.h"
#include "personalize/eval_sets.h"
#include "tests/support/data_test_util.h"

namespace auxft::datasets {
namespace {

using namespace synth;
using data::testing::fresh_dir;
using data::testing::read_text;
namespace fs = std::filesystem;

// Fraction of the object's saturated pixels (S > 0.35, V > 0.15) whose hue
// lies within `tol` degrees of `hue`.
double fraction_in_family(const ObjectImage& o, double hue, double tol) {
  cv::Mat hsv;
  cv::cvtColor(o.bgr, hsv, cv::COLOR_BGR2HSV_FULL);  // H in 0..255 for 0..360 deg
  int64_t n = 0, in = 0;
  for (int y = 0; y < hsv.rows; ++y)
    for (int x = 0; x < hsv.cols; ++x) {
      const cv::Vec3b p = hsv.at<cv::Vec3b>(y, x);
      if (!o.mask.at<uint8_t>(y, x) || p[1] < 0.35 * 255 || p[2] < 0.15 * 255) continue;
      ++n;
      const double d = std::fabs(std::remainder(p[0] * 360.0 / 256.0 - hue, 360.0));
      in += d <= tol;
    }
  return n > 0 ? static_cast<double>(in) / n : 0.0;
}

TEST(SynthV2, InstancesOfAClassShareItsColourFamily) {
  // Hue quantisation (1.4 deg) and anti-aliased edges: 4 deg of slack.
  const double tol = kFamilyHalfWidthDeg + 4;
  double worst = 1.0, v1_worst = 1.0;
  for (int cls = 0; cls < kNumCoarse; ++cls) {
    for (int id : {0, 1, 2, 7, 23, 399, kPersonalBase, kPersonalBase + 1, kPersonalBase + 2}) {
      const SynthClass& c = synth_classes()[static_cast<size_t>(cls)];
      worst = std::min(worst, fraction_in_family(render_object(c, instance_appearance_v2(5, cls, id)), family_hue(cls), tol));
      v1_worst = std::min(v1_worst, fraction_in_family(render_object(c, instance_appearance(5, cls, id)), family_hue(cls), tol));
    }
  }
  EXPECT_GE(worst, 0.97);
  EXPECT_LT(v1_worst, 0.5);  // the measure does tell worlds apart: v1 hues are spread over the circle
}

TEST(SynthV2, PersonalInstancesOfAClassDifferInPattern) {
  for (int cls = 0; cls < kNumCoarse; ++cls) {
    std::set<int> patterns;
    std::vector<ObjectImage> imgs;
    for (int p = 0; p < kPersonalPerClass; ++p) {
      const Appearance a = instance_appearance_v2(9, cls, kPersonalBase + p);
      patterns.insert(static_cast<int>(a.pattern));
      imgs.push_back(render_object(synth_classes()[static_cast<size_t>(cls)], a));
    }
    EXPECT_EQ(patterns.size(), static_cast<size_t>(kPersonalPerClass)) << "class " << cls;
    for (int i = 0; i < kPersonalPerClass; ++i)
      for (int j = i + 1; j < kPersonalPerClass; ++j) {
        // Same shape (identical mask), different surface: > 5 % of the
        // object's pixels differ by more than 30 grey levels in some channel
        // (the clock's neutral face leaves only its rim to the pattern: 7-9 %).
        EXPECT_EQ(cv::countNonZero(imgs[i].mask != imgs[j].mask), 0);
        cv::Mat diff, big;
        cv::absdiff(imgs[i].bgr, imgs[j].bgr, diff);
        cv::Mat chan[3];
        cv::split(diff, chan);
        big = (chan[0] > 30) | (chan[1] > 30) | (chan[2] > 30);
        EXPECT_GT(cv::countNonZero(big & imgs[i].mask), 0.05 * cv::countNonZero(imgs[i].mask)) << cls << " " << i << j;
      }
  }
}

TEST(SynthV2, NoPreTrainingInstanceNearAPersonalOne) {
  const Appearance a = instance_appearance_v2(3, 2, kPersonalBase);
  EXPECT_TRUE(near_duplicate(a, a));
  Appearance b = a;
  b.angle = a.angle + M_PI - 0.1;  // orientation is mod 180 deg: still the same look
  EXPECT_TRUE(near_duplicate(a, b));
  b.period = a.period * 1.3;
  EXPECT_FALSE(near_duplicate(a, b));
  b = a;
  b.placement = a.placement == Placement::kTop ? Placement::kBottom : Placement::kTop;
  EXPECT_FALSE(near_duplicate(a, b));
  // The paper scale's pool: 400 ids per class, none near a personal instance.
  const int pool = scale_config("paper", "v2").instance_pool;
  EXPECT_EQ(pool, 400);
  EXPECT_LT(pool, kPersonalBase);  // personal ids are never drawn for pre-training
  int64_t clashes = 0;
  for (int cls = 0; cls < kNumCoarse; ++cls)
    for (int id = 0; id < pool; ++id)
      for (int p = 0; p < kPersonalPerClass; ++p)
        clashes += near_duplicate(instance_appearance_v2(3, cls, id), instance_appearance_v2(3, cls, kPersonalBase + p));
  EXPECT_EQ(clashes, 0);
}

TEST(SynthV2, WorldAndScaleAreChecked) {
  EXPECT_THROW(scale_config("paper", "v1"), std::invalid_argument);
  EXPECT_THROW(scale_config("full", "v2"), std::invalid_argument);
  EXPECT_THROW(scale_config("small", "v3"), std::invalid_argument);
  try {
    scale_config("paper", "v1");
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("'paper'"), std::string::npos) << e.what();
  }
  EXPECT_EQ(scale_config("small").world, World::kV1);
  EXPECT_EQ(scale_config("paper", "v2").train, 1200);
}

SynthOptions v2_options(const fs::path& out, uint64_t seed, int threads) {
  SynthOptions so;
  so.out = out.string();
  so.world = "v2";
  so.seed = seed;
  so.threads = threads;
  so.quiet = true;
  return so;
}

// Longest and shortest box side, in 14-px oracle cells at --imgsz 224, of
// every labelled object under pod/<sub>/.
std::pair<double, double> box_cells(const fs::path& pod, const std::string& sub) {
  double min_long = 1e9, min_short = 1e9;
  for (const auto& e : fs::directory_iterator(pod / sub / "labels")) {
    const cv::Mat img = cv::imread((pod / sub / "images" / e.path().stem()).string() + ".jpg");
    const double to_cells = 224.0 / std::max(img.cols, img.rows) / 14.0;
    std::istringstream in(read_text(e.path()));
    for (double c, x, y, w, h; in >> c >> x >> y >> w >> h;) {
      const double wc = w * img.cols * to_cells, hc = h * img.rows * to_cells;
      min_long = std::min(min_long, std::max(wc, hc));
      min_short = std::min(min_short, std::min(wc, hc));
    }
  }
  return {min_long, min_short};
}

TEST(SynthV2, SmallScaleHasTheLayoutsAndLargePersonalObjects) {
  const auto root = fresh_dir();
  const SynthReport rep = generate_synth(v2_options(root / "synth", 7, 0));
  const fs::path pod = rep.pod_dir;
  for (const char* f : {"class_to_images.json", "data.yaml"}) EXPECT_TRUE(fs::exists(pod / f)) << f;
  EXPECT_NE(read_text(pod / "data.yaml").find("idmap:"), std::string::npos);
  for (const char* f : {"oidv6-class-descriptions.csv", "oidv6-train-annotations-bbox.csv",
                        "validation-annotations-bbox.csv", "test-annotations-bbox.csv", "ground_truth.json"})
    EXPECT_TRUE(fs::exists(fs::path(rep.openimages_dir) / f)) << f;

  // The importer produces the generator's counts, as for v1.
  OpenImagesOptions io;
  io.src = rep.openimages_dir;
  io.out = (root / "yolo").string();
  io.quiet = true;
  const OpenImagesReport imp = import_openimages(io);
  const auto truth = read_synth_ground_truth(rep.openimages_dir + "/ground_truth.json");
  ASSERT_EQ(imp.splits.size(), truth.size());
  for (const auto& t : truth) {
    for (const auto& s : imp.splits) {
      if (s.split == t.split) EXPECT_EQ(s.per_class, t.per_class) << t.split;
    }
  }

  // The eval loader opens pod/ (support 5 per instance, queries light + dark).
  personalize::EvalSetOptions eo;
  eo.kind = personalize::EvalSetKind::kPOD;
  eo.root = rep.pod_dir;
  eo.scan.quiet = true;
  const auto set = personalize::EvalSet::open(eo);
  EXPECT_EQ(set.support_set()->size(), 90u);
  EXPECT_EQ(set.query_set()->size(), 108u);

  // Personal objects cover several oracle cells at 224: long side >= 5 cells
  // in support images and crops, >= 4.5 in full scenes (a partly hidden object
  // in a 320x224 scene; 4.8 measured), and bottles and phones are narrow:
  // short side >= 2 cells.
  for (const char* sub : {"train", "val", "val_crop"}) {
    const auto [lo, sh] = box_cells(pod, sub);
    std::printf("v2 pod/%s: min box long side %.1f cells, short side %.1f cells at 224\n", sub, lo, sh);
    EXPECT_GE(lo, std::string(sub) == "val" ? 4.5 : 5.0) << sub;
    EXPECT_GE(sh, 2.0) << sub;
  }
}

TEST(SynthV2, SameSeedSameBytesWhateverTheThreadCount) {
  const auto root = fresh_dir();
  auto tiny = [&](const char* name, uint64_t seed, int threads) {
    SynthOptions so = v2_options(root / name, seed, threads);
    so.train_images = 10, so.val_images = 3, so.test_images = 0;
    return generate_synth(so);
  };
  const SynthReport a = tiny("a", 3, 1), b = tiny("b", 3, 2);
  int64_t files = 0;
  const fs::path a_root = fs::path(a.openimages_dir).parent_path();
  for (const auto& e : fs::recursive_directory_iterator(a_root))
    if (e.is_regular_file() && e.path().filename() != "data.yaml") {  // data.yaml holds its absolute path
      const fs::path rel = fs::relative(e.path(), a_root);
      EXPECT_EQ(read_text(e.path()), read_text(fs::path(b.openimages_dir).parent_path() / rel)) << rel;
      ++files;
    }
  EXPECT_GT(files, 13 + 90 * 2);  // pre-training images and every POD file compared
  EXPECT_EQ(tiny("a", 3, 2).files_written, 0);
  const SynthReport c = tiny("c", 4, 2);
  EXPECT_NE(read_text(fs::path(a.pod_dir) / "train/images/bottle1_0.jpg"),
            read_text(fs::path(c.pod_dir) / "train/images/bottle1_0.jpg"));
}

}  // namespace
}  // namespace auxft::datasets
