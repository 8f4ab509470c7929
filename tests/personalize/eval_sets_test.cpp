// Evaluation-set loaders (PerSeg, CORe50, iCubWorld, POD) on tiny fixtures in
// the AuXFT release layouts, and the CPython random emulation behind POD's
// episodes.
#include "personalize/eval_sets.h"

#include <gtest/gtest.h>

#include "personalize/py_random.h"
#include "datasets/remap.h"
#include "tests/support/data_test_util.h"

namespace auxft::personalize {
namespace {

using data::DataError;
using data::DataYaml;
using data::LabelOptions;
using data::ScanOptions;
using datasets::find_table;
namespace fs = std::filesystem;

using data::testing::fresh_dir;
using data::testing::numbered;
using data::testing::write_image;
using data::testing::write_text;

const ScanOptions kQuiet{LabelOptions{}, false, true, "t", {}};

// Values printed by CPython 3.11.7 (the reference pins 3.11.5; the random
// module is unchanged between them).
TEST(PyRandom, MatchesCPython) {
  PyRandom r(0);
  EXPECT_EQ(r.getrandbits(32), 3626764237u);
  EXPECT_DOUBLE_EQ(r.random(), 0.3852453064766108);
  PyRandom big((1ull << 40) + 7);  // a two-word key
  EXPECT_EQ(big.getrandbits(32), 2635837658u);
  PyRandom s(42);
  EXPECT_EQ(s.sample(5, 1), (std::vector<size_t>{0}));
  EXPECT_EQ(s.sample(5, 3), (std::vector<size_t>{0, 2, 4}));
  EXPECT_EQ(s.sample(30, 4), (std::vector<size_t>{7, 4, 23, 3}));
  PyRandom set_method(3);  // n = 100 > 85: CPython's set-based branch
  EXPECT_EQ(set_method.sample(100, 10), (std::vector<size_t>{30, 75, 69, 16, 47, 77, 60, 80, 74, 8}));
  // random.seed(e); [random.sample(range(5), 1)[0] for _ in range(6)]
  const std::vector<std::pair<uint64_t, std::vector<size_t>>> episodes = {
      {0, {3, 3, 0, 2, 4, 3}}, {1, {1, 4, 0, 2, 0, 3}}, {7, {2, 1, 3, 0, 0, 4}}, {99, {3, 3, 1, 4, 1, 1}}};
  for (const auto& [e, want] : episodes) {
    PyRandom p(e);
    std::vector<size_t> got;
    for (int i = 0; i < 6; ++i) got.push_back(p.sample(5, 1)[0]);
    EXPECT_EQ(got, want) << "seed " << e;
  }
  EXPECT_THROW(s.sample(3, 4), std::invalid_argument);
}

// A YOLO folder <dir>/{images,labels} with the given files, one box each.
void yolo_folder(const fs::path& dir, const std::vector<std::pair<std::string, int>>& files) {
  for (const auto& [name, fine] : files) {
    write_image(dir / "images" / name, 24, 16);
    write_text(dir / "labels" / (fs::path(name).stem().string() + ".txt"),
               std::to_string(fine) + " 0.5 0.5 0.4 0.6\n");
  }
}

void meta_yaml(const fs::path& p) {
  write_text(p, "coarse_names: [c0, c1, c2, c3]\nfine_names: [f0, f1, f2, f3, f4, f5]\nidmap: {0: 1, 1: 1, 2: 3, 3: 3, 4: 0, 5: 0}\n");
}

TEST(EvalSets, PerSegEpisodesFromTheFile) {
  const auto root = fresh_dir();
  yolo_folder(root, {{"a.jpg", 0}, {"b.jpg", 1}, {"c.jpg", 2}, {"d.jpg", 2}});
  write_text(root / "episodes.json",
             R"([{"train": ["a.jpg", "c.jpg"], "val": ["b.jpg", "d.jpg"]}, {"train": ["d.jpg"], "val": ["a.jpg"]}])");
  meta_yaml(root / "meta.yaml");
  const EvalSet s = EvalSet::open({EvalSetKind::kPerSeg, root.string(), (root / "meta.yaml").string(), 1, 3, kQuiet});
  EXPECT_EQ(s.support_set()->size(), 4u);
  EXPECT_EQ(s.support_set(), s.query_set());  // one folder for both
  EXPECT_EQ(s.episodes_in_file(), 2);
  EXPECT_EQ(s.episode(0).support, (std::vector<int64_t>{0, 2}));
  EXPECT_EQ(s.episode(0).query, (std::vector<int64_t>{1, 3}));
  EXPECT_EQ(s.episode(3).support, (std::vector<int64_t>{3}));  // e % len
  EXPECT_EQ(s.meta().valid_coarse(), (std::vector<int>{0, 1, 3}));
  const auto coarse = s.with_coarse_labels(*s.support_set());
  EXPECT_EQ((*coarse)[2].boxes[0].cls, 3);
  EXPECT_EQ(coarse->names().size(), 4u);
  EXPECT_EQ((*s.support_set())[2].boxes[0].cls, 2);  // the original keeps fine ids
}

TEST(EvalSets, Core50AndICubUseTrainForSupportAndQuery) {
  for (EvalSetKind kind : {EvalSetKind::kCORe50, EvalSetKind::kICubWorld}) {
    const auto root = fresh_dir(eval_set_name(kind));
    yolo_folder(root / "train", {{"C_01_01_000.png", 0}, {"C_01_02_000.png", 1}, {"C_02_01_000.png", 4}});
    yolo_folder(root / "val", {{"C_09_01_000.png", 0}});
    write_text(root / "episodes_5shot.json", R"([{"train": ["C_01_02_000.png"], "val": ["C_01_01_000.png", "C_02_01_000.png"]}])");
    meta_yaml(root / "data.yaml");  // picked up from the root because it has an idmap
    const EvalSet s = EvalSet::open({kind, root.string(), "", 5, 3, kQuiet});
    EXPECT_EQ(s.support_set()->size(), 3u);
    EXPECT_EQ(s.episode(0).support, (std::vector<int64_t>{1}));
    EXPECT_EQ(s.episode(0).query, (std::vector<int64_t>{0, 2}));
    // The 1-shot file is another file.
    EXPECT_THROW(EvalSet::open({kind, root.string(), "", 1, 3, kQuiet}), DataError);
  }
}

TEST(EvalSets, UnknownImageInAnEpisodeIsAnErrorNamingIt) {
  const auto root = fresh_dir();
  yolo_folder(root, {{"a.jpg", 0}});
  write_text(root / "episodes.json", R"([{"train": ["a.jpg"], "val": ["zz.jpg"]}])");
  meta_yaml(root / "m.yaml");
  try {
    EvalSet::open({EvalSetKind::kPerSeg, root.string(), (root / "m.yaml").string(), 1, 3, kQuiet});
    FAIL();
  } catch (const DataError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("episodes.json: episode 0 val: image 'zz.jpg' is not in the image folder"), std::string::npos)
        << msg;
  }
}

// `auxft eval fewshot` on a POD root whose data.yaml maps a fine id outside
// the fine classes: rejected when the set is opened, naming the data.yaml and
// the entry (it used to reach idmap_vector() and write out of bounds).
TEST(EvalSets, BadIdmapInTheRootDataYamlIsAnErrorNamingIt) {
  const auto root = fresh_dir();
  write_text(root / "class_to_images.json", R"({"f0": ["f0_0"]})");
  yolo_folder(root / "train", {{"f0_0.jpg", 0}});
  yolo_folder(root / "val_crop", {{"q.jpg", 0}});
  for (const char* bad : {"-7: 0", "2147483647: 0"}) {
    write_text(root / "data.yaml", std::string("coarse_names: [c0, c1]\nfine_names: [f0, f1]\nidmap: {0: 1, ") + bad + "}\n");
    try {
      const EvalSet s = EvalSet::open({EvalSetKind::kPOD, root.string(), "", 1, 3, kQuiet});
      ADD_FAILURE() << "accepted idmap entry " << bad;
    } catch (const DataError& e) {
      const std::string msg = e.what();
      const std::string entry = std::string(bad).replace(std::string(bad).find(':'), 1, " ->");
      EXPECT_NE(msg.find((root / "data.yaml").string() + ":3: idmap " + entry), std::string::npos) << msg;
    }
  }
}

// POD: random.seed(e), then per class (file order) random.sample(list, S).
TEST(EvalSets, PodEpisodesReproduceTheReferenceSampling) {
  const auto root = fresh_dir();
  std::vector<std::pair<std::string, int>> train;
  std::string c2i = "{";
  for (int c = 0; c < 6; ++c) {
    c2i += std::string(c ? ", " : "") + "\"" + numbered("f", c) + "\": [";
    for (int k = 0; k < 5; ++k) {
      const std::string stem = numbered("f", c).append("_").append(std::to_string(k));
      train.push_back({stem + ".jpg", c});
      c2i += std::string(k ? ", " : "") + "\"" + stem + "\"";
    }
    c2i += "]";
  }
  write_text(root / "class_to_images.json", c2i + "}");
  yolo_folder(root / "train", train);
  for (const char* v : {"val", "val_light", "val_dark", "val_crop", "val_crop_light", "val_crop_dark"})
    yolo_folder(root / v, {{std::string(v) + "_q.jpg", 1}});
  yolo_folder(root / "val_dark", {{"more.jpg", 2}});
  meta_yaml(root / "m.yaml");
  const EvalSet s = EvalSet::open({EvalSetKind::kPOD, root.string(), (root / "m.yaml").string(), 1, 3, kQuiet});
  EXPECT_EQ(s.episodes_in_file(), 0);
  EXPECT_EQ(fs::path((*s.query_set())[0].image).filename(), "val_crop_q.jpg");  // default val_mode 3
  const auto& train_set = *s.support_set();
  auto pick = [&](int64_t e) {
    std::vector<std::string> stems;
    for (int64_t i : s.episode(e).support) stems.push_back(fs::path(train_set[static_cast<size_t>(i)].image).stem());
    return stems;
  };
  // CPython: seed 0 draws 3, 3, 0, 2, 4, 3 (see PyRandom.MatchesCPython).
  EXPECT_EQ(pick(0), (std::vector<std::string>{"f0_3", "f1_3", "f2_0", "f3_2", "f4_4", "f5_3"}));
  EXPECT_EQ(pick(7), (std::vector<std::string>{"f0_2", "f1_1", "f2_3", "f3_0", "f4_0", "f5_4"}));
  EXPECT_EQ(s.episode(0).query.size(), 1u);
  // More shots than images: the whole list.
  const EvalSet s9 = EvalSet::open({EvalSetKind::kPOD, root.string(), (root / "m.yaml").string(), 9, 2, kQuiet});
  EXPECT_EQ(s9.episode(0).support.size(), 30u);
  EXPECT_EQ(s9.query_set()->size(), 2u);  // val_dark
  EXPECT_THROW(pod_val_folder(6), std::invalid_argument);
}

TEST(EvalSets, ShippedMetaTablesMatchThePaperSets) {
  struct Want {
    EvalSetKind kind;
    size_t fine;
    std::vector<int> valid;
  };
  // auxft.md §5.
  const Want wants[] = {
      {EvalSetKind::kPerSeg, 39, {1, 10, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23}},
      {EvalSetKind::kPOD, 45, {0, 1, 2, 3, 4, 7, 8, 10, 12, 14, 18, 19, 24, 25, 27}},
      {EvalSetKind::kICubWorld, 32, {0, 3, 24, 26, 29, 30}},
      {EvalSetKind::kCORe50, 50, {2, 3, 4, 6, 7, 8, 9, 10, 11, 12}},
  };
  for (const auto& w : wants) {
    const DataYaml y = DataYaml::load(find_table(std::string(eval_set_name(w.kind)) + ".yaml"));
    EXPECT_EQ(y.fine_names.size(), w.fine) << eval_set_name(w.kind);
    EXPECT_EQ(y.coarse_names.size(), 31u);
    EXPECT_EQ(y.idmap.size(), w.fine);
    EXPECT_EQ(y.valid_coarse(), w.valid) << eval_set_name(w.kind);
  }
  const DataYaml pod = DataYaml::load(find_table("pod.yaml"));
  EXPECT_EQ(pod.fine_names[39], "shoe1");
  EXPECT_EQ(pod.idmap.at(39), 19);
  const DataYaml perseg = DataYaml::load(find_table("perseg.yaml"));
  EXPECT_EQ(perseg.fine_names[12], "colorful_sneaker");
  EXPECT_EQ(perseg.idmap.at(12), 19);
}

}  // namespace
}  // namespace auxft::personalize
