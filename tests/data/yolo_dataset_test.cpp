// data.yaml parsing and dataset scanning (images -> labels, backgrounds,
// truncated images).
#include "data/yolo_dataset.h"

#include <gtest/gtest.h>

#include "data/image_check.h"
#include "tests/support/data_test_util.h"

namespace auxft::data {
namespace {

using testing::fresh_dir;
using testing::truncate_file;
using testing::write_image;
using testing::write_text;

const ScanOptions kQuiet{LabelOptions{}, false, true, "t", {}};

TEST(DataYaml, DictOrListNamesRelativePathsAndListFiles) {
  const auto root = fresh_dir();
  write_text(root / "ds/data.yaml",
             "path: .\ntrain: [images/train, extra/list.txt]\nval: images/val\nnames:\n  0: cat\n  1: dog\n");
  const DataYaml y = DataYaml::load((root / "ds/data.yaml").string());
  EXPECT_EQ(y.root, (root / "ds").lexically_normal());
  ASSERT_EQ(y.split("train").size(), 2u);
  EXPECT_EQ(y.split("train")[1], root / "ds/extra/list.txt");
  EXPECT_EQ(y.names, (std::vector<std::string>{"cat", "dog"}));
  EXPECT_FALSE(y.has_split("test"));

  write_text(root / "l.yaml", "train: a\nnames: [x, y, z]\n");
  EXPECT_EQ(DataYaml::load((root / "l.yaml").string()).names.size(), 3u);
  EXPECT_EQ(DataYaml::load((root / "l.yaml").string()).root, root);
}

TEST(DataYaml, ErrorsNameTheFile) {
  const auto root = fresh_dir();
  const struct {
    const char* text;
    const char* expect;
  } cases[] = {
      {"train: a\n", "missing 'names'"},
      {"train: a\nnames: {0: a, 2: b}\n", "ids must be 0..N-1, 1 is missing"},
      {"train: a\nnames: {x: a}\n", "is not an integer"},
      {"train: [a\nnames: [a]\n", "YAML syntax error"},
      {"train: a\nnames: [a]\nidmap: {0: 40}\ncoarse_names: [p, q]\n", "idmap 0 -> 40 is not a coarse id"},
  };
  for (const auto& c : cases) {
    write_text(root / "d.yaml", c.text);
    try {
      DataYaml::load((root / "d.yaml").string());
      ADD_FAILURE() << "accepted " << c.text;
    } catch (const DataError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find((root / "d.yaml").string()), std::string::npos) << msg;
      EXPECT_NE(msg.find(c.expect), std::string::npos) << msg;
    }
  }
  EXPECT_THROW(DataYaml::load((root / "missing.yaml").string()), DataError);
}

// Every idmap entry is checked when the yaml is read: a key outside the fine
// ids once made idmap_vector() write out of bounds ({-7: 0}: a heap overflow;
// {2147483647: 0}: a signed overflow of key + 1, then a wild write).
TEST(DataYaml, IdmapEntriesAreCheckedWhenRead) {
  const auto root = fresh_dir();
  const std::string head = "train: a\nfine_names: [f0, f1]\ncoarse_names: [p, q]\nidmap:\n";
  const struct {
    const char* entries;
    const char* expect;
  } cases[] = {
      {"  0: 1\n  -7: 0\n", ":6: idmap -7 -> 0: fine id -7 is not in [0, 2)"},
      {"  2147483647: 0\n", ":5: idmap 2147483647 -> 0: fine id 2147483647 is not in [0, 2)"},
      {"  99999999999: 0\n", ":5: idmap 99999999999 -> 0: fine id 99999999999 is not in [0, 2)"},
      {"  2: 0\n", ":5: idmap 2 -> 0: fine id 2 is not in [0, 2)"},
      {"  0: 1\n  1: -1\n", ":6: idmap 1 -> -1 is not a coarse id in [0, 2)"},
      {"  0: 1\n  1: 2\n", ":6: idmap 1 -> 2 is not a coarse id in [0, 2)"},
      {"  0: 1\n  00: 0\n", ":6: idmap: fine id 0 appears twice (first on line 5)"},
      {"  x: 1\n", ":5: idmap: fine id 'x' is not an integer"},
      {"  0: one\n", ":5: idmap 0 -> 'one': the coarse id is not an integer"},
  };
  for (const auto& c : cases) {
    write_text(root / "d.yaml", head + c.entries);
    try {
      const DataYaml y = DataYaml::load((root / "d.yaml").string());
      ADD_FAILURE() << "accepted " << c.entries << " (idmap_vector size " << y.idmap_vector().size() << ")";
    } catch (const DataError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find((root / "d.yaml").string() + c.expect), std::string::npos) << msg;
    }
  }
  // Without fine_names the fine ids are the `names` ids.
  write_text(root / "n.yaml", "train: a\nnames: [a, b, c]\ncoarse_names: [p]\nidmap: {2: 0, 3: 0}\n");
  EXPECT_THROW(DataYaml::load((root / "n.yaml").string()), DataError);
  write_text(root / "ok.yaml", head + "  1: 0\n");
  const DataYaml ok = DataYaml::load((root / "ok.yaml").string());
  EXPECT_EQ(ok.idmap_vector(), (std::vector<int>{-1, 0}));  // one entry per fine id, -1 = unmapped
  EXPECT_EQ(ok.valid_coarse(), (std::vector<int>{0}));
}

TEST(YoloDataset, ScansImagesLabelsBackgroundsAndListFiles) {
  const auto root = fresh_dir();
  write_image(root / "images/train/a.jpg", 20, 10);
  write_image(root / "images/train/sub/b.png", 20, 10);
  write_image(root / "images/train/c.jpg", 20, 10);  // no label file: background
  write_text(root / "labels/train/a.txt", "0 0.5 0.5 0.2 0.2\n1 0.1 0.1 0.1 0.1\n");
  write_text(root / "labels/train/sub/b.txt", "1 0.5 0.5 0.2 0.2\n");
  write_text(root / "images/train/notes.txt", "not an image");
  write_image(root / "other/images/d.jpg", 8, 8);
  write_text(root / "other/labels/d.txt", "0 0.5 0.5 1 1\n");
  write_text(root / "list.txt", "other/images/d.jpg\n\n");
  const YoloDataset ds = YoloDataset::scan({root / "images/train", root / "list.txt"}, {"a", "b"}, kQuiet);
  ASSERT_EQ(ds.size(), 4u);
  EXPECT_EQ(fs::path(ds[0].image).filename(), "a.jpg");
  EXPECT_EQ(fs::path(ds[1].image).filename(), "c.jpg");
  EXPECT_EQ(fs::path(ds[2].image).filename(), "b.png");
  EXPECT_TRUE(ds[1].boxes.empty());
  EXPECT_EQ(ds.stats().missing, 1);
  EXPECT_EQ(ds.class_counts(), (std::vector<int64_t>{2, 2}));
  EXPECT_EQ(ds.find_by_filename("b.png"), 2);
  EXPECT_EQ(ds.find_by_filename("d", true), 3);
  EXPECT_EQ(ds.find_by_filename("zzz.jpg"), -1);
  EXPECT_NE(ds.summary().find("4 images, 1 backgrounds, 0 corrupt, 4 boxes"), std::string::npos) << ds.summary();
}

TEST(YoloDataset, ClassIdBeyondTheNamesIsAnErrorNamingFileAndLine) {
  const auto root = fresh_dir();
  write_image(root / "images/a.jpg", 8, 8);
  write_text(root / "labels/a.txt", "0 0.5 0.5 0.2 0.2\n2 0.5 0.5 0.2 0.2\n");
  try {
    YoloDataset::scan({root / "images"}, {"x", "y"}, kQuiet);
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find((root / "labels/a.txt").string() + ":2: class id 2 >= number of classes 2"),
              std::string::npos)
        << e.what();
  }
  ScanOptions lenient = kQuiet;
  lenient.labels.lenient = true;
  lenient.labels.max_warnings = 0;
  const YoloDataset ds = YoloDataset::scan({root / "images"}, {"x", "y"}, lenient);
  EXPECT_EQ(ds.stats().bad_lines, 1);
  EXPECT_EQ(ds[0].boxes.size(), 1u);
}

TEST(YoloDataset, TruncatedAndEmptyImagesAreReportedAndSkipped) {
  const auto root = fresh_dir();
  write_image(root / "images/good.jpg", 64, 48);
  write_image(root / "images/cut.jpg", 64, 48);
  truncate_file(root / "images/cut.jpg", fs::file_size(root / "images/cut.jpg") / 2);
  write_image(root / "images/cut.png", 64, 48);
  truncate_file(root / "images/cut.png", fs::file_size(root / "images/cut.png") - 12);
  write_text(root / "images/empty.jpg", "");
  write_text(root / "images/junk.jpg", "this is not a jpeg at all");
  EXPECT_EQ(check_image_file((root / "images/good.jpg").string(), true), "");
  EXPECT_EQ(check_image_file((root / "images/cut.jpg").string()), "truncated JPEG (no end-of-image marker)");
  EXPECT_EQ(check_image_file((root / "images/cut.png").string()), "truncated PNG (no IEND chunk)");
  EXPECT_EQ(check_image_file((root / "images/empty.jpg").string()), "empty file");
  EXPECT_NE(check_image_file((root / "images/junk.jpg").string()), "");
  EXPECT_EQ(check_image_file((root / "images/none.jpg").string()), "cannot open file");

  ScanOptions verify = kQuiet;
  verify.verify_images = true;
  const YoloDataset ds = YoloDataset::scan({root / "images"}, {"a"}, verify);
  ASSERT_EQ(ds.size(), 1u);
  EXPECT_EQ(fs::path(ds[0].image).filename(), "good.jpg");
  ASSERT_EQ(ds.corrupt().size(), 4u);
  EXPECT_NE(ds.corrupt()[0].find("cut.jpg: truncated JPEG"), std::string::npos) << ds.corrupt()[0];
}

TEST(YoloDataset, RemapClassesThroughAnIdmap) {
  const auto root = fresh_dir();
  write_image(root / "images/a.jpg", 8, 8);
  write_text(root / "labels/a.txt", "0 0.5 0.5 0.2 0.2\n2 0.4 0.5 0.2 0.2\n");
  YoloDataset ds = YoloDataset::scan({root / "images"}, {"f0", "f1", "f2"}, kQuiet);
  ds.remap_classes({5, 5, 7}, {"c0", "c1", "c2", "c3", "c4", "c5", "c6", "c7"});
  EXPECT_EQ(ds[0].boxes[0].cls, 5);
  EXPECT_EQ(ds[0].boxes[1].cls, 7);
  EXPECT_THROW(ds.remap_classes({1}, {}), DataError);
}

}  // namespace
}  // namespace auxft::data
