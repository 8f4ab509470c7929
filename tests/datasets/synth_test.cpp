// The synthetic benchmark: synth -> openimages import gives a YOLO dataset
// whose per-class box counts equal the generator's ground truth; the output
// is deterministic for a seed and independent of the thread count.
#include "datasets/synth.h"

#include <gtest/gtest.h>

#include <chrono>

#include "personalize/eval_sets.h"
#include "datasets/openimages.h"
#include "datasets/remap.h"
#include "data/yolo_dataset.h"
#include "tests/support/data_test_util.h"

namespace auxft::datasets {
namespace {

using data::DataYaml;
using data::LabelOptions;
using data::ScanOptions;
using data::YoloDataset;
using personalize::Episode;
using personalize::EvalSet;
using personalize::EvalSetKind;
using personalize::EvalSetOptions;
namespace fs = std::filesystem;

using data::testing::fresh_dir;
using data::testing::read_text;

const ScanOptions kQuietScan{LabelOptions{}, true, true, "scan"};

// Acceptance: `auxft data synth` (default small scale) then `auxft data
// openimages` on its output.
TEST(Synth, SmallScaleImportsToTheGroundTruthCounts) {
  const auto root = fresh_dir();
  SynthOptions so;
  so.out = (root / "synth").string();
  so.seed = 7;
  so.quiet = true;
  const auto t0 = std::chrono::steady_clock::now();
  const SynthReport rep = generate_synth(so);
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(secs, 60.0) << "the small scale must generate in under a minute";
  std::printf("synth small: %.1f s, %lld files\n", secs, static_cast<long long>(rep.files_written));

  OpenImagesOptions io;
  io.src = rep.openimages_dir;
  io.out = (root / "yolo").string();
  io.quiet = true;
  const OpenImagesReport imp = import_openimages(io);
  ASSERT_EQ(imp.splits.size(), 3u);
  EXPECT_TRUE(imp.remap_missing.size() > 0);  // the synthetic descriptions list only its own classes

  const auto truth = read_synth_ground_truth(rep.openimages_dir + "/ground_truth.json");
  ASSERT_EQ(truth.size(), 3u);
  const DataYaml y = DataYaml::load(imp.data_yaml);
  ASSERT_EQ(y.names.size(), 31u);
  int64_t depictions = 0, distractors = 0;
  for (const auto& t : truth) {
    const std::string out_split = t.split == "validation" ? "val" : t.split;
    SCOPED_TRACE(t.split);
    const YoloDataset ds = YoloDataset::from_yaml(y, out_split, kQuietScan);
    EXPECT_EQ(static_cast<int64_t>(ds.size()), t.images_with_boxes);
    EXPECT_TRUE(ds.corrupt().empty());
    const std::vector<int64_t> counts = ds.class_counts();
    ASSERT_EQ(counts.size(), t.per_class.size());
    EXPECT_EQ(counts, t.per_class);
    int64_t classes_present = 0;
    for (auto c : counts) classes_present += c > 0;
    if (t.split == "train") {
      EXPECT_EQ(classes_present, 6);  // bottle, mug, ball, book, clock, phone
    }
    depictions += t.depiction_rows;
    distractors += t.distractor_rows;
    // The importer's own report agrees.
    for (const auto& s : imp.splits) {
      if (s.split == t.split) {
        EXPECT_EQ(s.per_class, t.per_class);
      }
    }
  }
  // The filter and the remap were really exercised.
  EXPECT_GT(depictions, 0);
  EXPECT_GT(distractors, 0);
  const ClassRemap remap = ClassRemap::load(find_table(kRemapTableName));
  EXPECT_EQ(y.names, remap.names());

  // The POD-layout part opens with the POD loader: 6 classes x 3 instances.
  EvalSetOptions eo;
  eo.kind = EvalSetKind::kPOD;
  eo.root = rep.pod_dir;
  const EvalSet pod = EvalSet::open(eo);
  EXPECT_EQ(pod.meta().fine_names.size(), 18u);
  EXPECT_EQ(pod.support_set()->size(), 90u);  // 5 training images per instance
  EXPECT_EQ(pod.query_set()->size(), 108u);   // val_crop: 3 scenes x light/dark per instance
  EXPECT_EQ(pod.meta().valid_coarse(), (std::vector<int>{0, 3, 7, 11, 18, 24}));
  const Episode e0 = pod.episode(0);
  EXPECT_EQ(e0.support.size(), 18u);
  for (int64_t i : e0.support) EXPECT_EQ(pod.support_set()->samples()[static_cast<size_t>(i)].boxes.size(), 1u);
  // Every validation scene holds its instance: fine ids of the file name.
  const auto val = EvalSet::open({EvalSetKind::kPOD, rep.pod_dir, "", 1, 0, kQuietScan});
  EXPECT_EQ(val.query_set()->size(), 108u);
  int64_t boxes = 0;
  for (const auto& s : val.query_set()->samples()) boxes += static_cast<int64_t>(s.boxes.size());
  EXPECT_EQ(boxes, 18 * 2 * (1 + 3 + 3));  // alone: 1, same class: 3, other classes: 3 objects
}

SynthOptions tiny(const fs::path& out, uint64_t seed, int threads) {
  SynthOptions so;
  so.out = out.string();
  so.seed = seed;
  so.threads = threads;
  so.quiet = true;
  so.train_images = 12, so.val_images = 4, so.test_images = 0;
  so.write_pod = false;
  return so;
}

TEST(Synth, SameSeedSameBytesWhateverTheThreadCount) {
  const auto root = fresh_dir();
  const SynthReport a = generate_synth(tiny(root / "a", 3, 1));
  const SynthReport b = generate_synth(tiny(root / "b", 3, 2));
  std::vector<std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(a.openimages_dir))
    if (e.is_regular_file()) files.push_back(fs::relative(e.path(), a.openimages_dir).string());
  EXPECT_EQ(files.size(), 3u + 1u + 16u);  // descriptions, 2 CSVs, ground truth + 16 images
  for (const auto& f : files) {
    EXPECT_EQ(read_text(fs::path(a.openimages_dir) / f), read_text(fs::path(b.openimages_dir) / f)) << f;
  }
  // Re-running into the same folder rewrites nothing.
  EXPECT_EQ(generate_synth(tiny(root / "a", 3, 2)).files_written, 0);
  // Another seed gives other scenes.
  const SynthReport c = generate_synth(tiny(root / "c", 4, 2));
  EXPECT_NE(read_text(fs::path(a.openimages_dir) / "oidv6-train-annotations-bbox.csv"),
            read_text(fs::path(c.openimages_dir) / "oidv6-train-annotations-bbox.csv"));
}

}  // namespace
}  // namespace auxft::datasets
