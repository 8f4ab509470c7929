// The OpenImages importer's output: a data.yaml that reads back as written
// whatever the folder and class names, re-runs that never mix two imports or
// touch a folder the importer did not make, and duplicate detection that
// stays linear on an image with many boxes.
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <chrono>
#include <cstdio>

#include "data/labels.h"
#include "datasets/openimages.h"
#include "data/yolo_dataset.h"
#include "openimages_test_util.h"

namespace auxft::datasets {
namespace {

using data::DataError;
using data::DataYaml;
using data::format_label_line;
using data::LabelOptions;
using data::YoloDataset;
namespace fs = std::filesystem;

using namespace testing;

// A remap table with these target names (display names Name0, Name1, ...),
// their descriptions, and one image with one box of each class.
fs::path make_named_tree(const fs::path& src, const std::vector<std::string>& names) {
  std::string remap = "openimages_display_name,target_class,target_id\n", desc = "LabelName,DisplayName\n";
  std::string rows = kOiHeader;
  for (size_t i = 0; i < names.size(); ++i) {
    std::string quoted = "\"";
    for (char c : names[i]) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
    remap += numbered("Name", static_cast<int>(i)) + "," + quoted + "\"," + std::to_string(i) + "\n";
    desc += numbered("/m/n", static_cast<int>(i)) + "," + numbered("Name", static_cast<int>(i)) + "\n";
    rows += "dddd000000000001,xclick," + numbered("/m/n", static_cast<int>(i)) + ",1,0.25,0.75,0.25,0.75,0,0,0,0,0\n";
  }
  write_text(src / "oidv6-class-descriptions.csv", desc);
  write_text(src / "validation-annotations-bbox.csv", rows);
  write_image(src / "validation" / "dddd000000000001.jpg", 32, 32);
  const fs::path table = src.parent_path() / (src.filename().string() + "_remap.csv");
  write_text(table, remap);
  return table;
}

TEST(OpenImagesYaml, OddFolderAndClassNamesReadBackExactly) {
  const auto root = fresh_dir();
  const std::vector<std::string> names = {
      "bottle: big", "my #1 class", "it's \"quoted\"", "\xc3\xbcn\xc3\xaf \xe2\x9c\x93 \xe7\x93\xb6",  // ünï ✓ 瓶
      "yes", "No", "123", "0x1F", "1e3", "null", "~", "- dash", "[list]", "{map}", "  padded  ", "@at",
      "a, b", "x: 'y' #z"};
  const std::vector<std::string> folders = {"my set #1", "a: b", "q'uo\"te", "\xc3\xbcn\xc3\xaf \xe2\x9c\x93",
                                            "x #1: 'y' \"z\" - [w]"};
  // The source folder name ends up in a comment: a newline in it must not end the comment.
  const fs::path src = root / "oi #1\nkey: value";
  const fs::path table = make_named_tree(src, names);
  for (const auto& folder : folders) {
    SCOPED_TRACE(folder);
    const fs::path out = root / folder;
    OpenImagesOptions o = oi_options(src, out);
    o.remap = table.string();
    const OpenImagesReport r = import_openimages(o);
    DataYaml y;
    ASSERT_NO_THROW(y = DataYaml::load((out / "data.yaml").string())) << read_text(out / "data.yaml");
    EXPECT_EQ(y.root, fs::absolute(out).lexically_normal());
    EXPECT_EQ(y.names, names);
    ASSERT_TRUE(y.has_split("val"));
    ASSERT_EQ(y.split("val").size(), 1u);
    EXPECT_EQ(y.split("val")[0], fs::absolute(out / "val" / "images").lexically_normal());
    EXPECT_FALSE(y.has_split("train"));
    const YAML::Node raw = YAML::LoadFile((out / "data.yaml").string());
    EXPECT_EQ(raw.size(), 3u);  // path, val, names: nothing from the comment leaked out
    // Words a YAML 1.1 reader (PyYAML) would turn into a bool, number or null are quoted.
    for (size_t i : {4, 5, 6, 7, 8, 9, 10}) EXPECT_EQ(raw["names"][i].Tag(), "!") << names[i];
    const auto ds = YoloDataset::from_yaml(y, "val", {LabelOptions{}, false, true, "val", {}});
    ASSERT_EQ(ds.size(), 1u);
    EXPECT_EQ(ds[0].boxes.size(), names.size());
    EXPECT_EQ(r.splits[0].boxes, static_cast<int64_t>(names.size()));
  }
}

TEST(OpenImagesRerun, ForeignFolderIsRefusedAndLeftUntouched) {
  const auto root = fresh_dir();
  const fs::path src = make_oi_tree(root), out = root / "mine";
  write_text(out / "data.yaml", "path: /elsewhere\ntrain: images\nnames: [a, b]\n");
  write_text(out / "notes.txt", "keep me\n");
  try {
    import_openimages(oi_options(src, out));
    FAIL() << "imported into a folder it did not make";
  } catch (const DataError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.rfind(out.string() + ": ", 0), 0u) << msg;
    EXPECT_NE(msg.find("not made by `auxft data openimages`"), std::string::npos) << msg;
    EXPECT_NE(msg.find("data.yaml, notes.txt"), std::string::npos) << msg;
  }
  EXPECT_EQ(snapshot(out), (std::map<std::string, std::string>{
                               {"data.yaml", "path: /elsewhere\ntrain: images\nnames: [a, b]\n"},
                               {"notes.txt", "keep me\n"}}));
  // The output of an older auxft (no manifest) is refused with a hint.
  const fs::path old = root / "old";
  write_text(old / "data.yaml", "# YOLO dataset written by `auxft data openimages` from x\nnames: [a]\n");
  try {
    import_openimages(oi_options(src, old));
    FAIL() << "imported into an unmarked folder";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("older auxft"), std::string::npos) << e.what();
  }
  // An existing empty folder is fine.
  fs::create_directories(root / "empty");
  EXPECT_EQ(import_openimages(oi_options(src, root / "empty")).splits[0].images, 2);
}

TEST(OpenImagesRerun, OtherCsvIsRefusedAndTheEarlierImportIsKept) {
  const auto root = fresh_dir();
  const fs::path src = make_oi_tree(root), out = root / "out";
  import_openimages(oi_options(src, out));
  const auto before = snapshot(out);
  const fs::path csv = src / "validation-annotations-bbox.csv";
  // A new CSV without image 2: its files would be stale in a mixed output.
  write_text(csv, std::string(kOiHeader) + "aaaa000000000001,xclick,/m/mug,1,0.1,0.5,0.2,0.6,0,0,0,0,0\n");
  try {
    import_openimages(oi_options(src, out));
    FAIL() << "mixed two imports";
  } catch (const DataError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(fs::absolute(csv).lexically_normal().string() + " changed"), std::string::npos) << msg;
    EXPECT_NE(msg.find("--replace"), std::string::npos) << msg;
  }
  EXPECT_EQ(snapshot(out), before);
}

TEST(OpenImagesRerun, ImageGoneFromTheSourceLeavesTheOutputToo) {
  const auto root = fresh_dir();
  const fs::path src = make_oi_tree(root), out = root / "out", fresh = root / "fresh";
  import_openimages(oi_options(src, out));
  ASSERT_TRUE(fs::exists(out / "val/images/aaaa000000000002.jpg"));
  fs::remove(src / "validation" / "aaaa000000000002.jpg");
  const OpenImagesReport r = import_openimages(oi_options(src, out));
  EXPECT_EQ(r.splits[0].missing_images, 2);
  EXPECT_FALSE(fs::exists(out / "val/images/aaaa000000000002.jpg"));
  EXPECT_FALSE(fs::exists(out / "val/labels/aaaa000000000002.txt"));
  EXPECT_EQ(read_text(out / "val/missing_images.txt"), "aaaa000000000002\naaaa000000000004\n");
  // Exactly what a fresh import of the same inputs leaves.
  import_openimages(oi_options(src, fresh));
  EXPECT_EQ(snapshot_neutral(out), snapshot_neutral(fresh));
}

// 50k distinct boxes on one ImageID, each 10th also repeated later: the old
// string search over the growing label text took ~30 s here (quadratic), the
// hash set well under a second.
TEST(OpenImagesDuplicates, ManyBoxesOnOneImageAreLinearAndExact) {
  const auto root = fresh_dir();
  const fs::path src = root / "oi", out = root / "out";
  write_oi_descriptions(src);
  constexpr int kBoxes = 50000, kEvery = 10;
  std::string rows = kOiHeader, expected, repeats;
  rows.reserve(64 * (kBoxes + kBoxes / kEvery));
  for (int i = 0; i < kBoxes; ++i) {
    // Dyadic coordinates: the importer's double arithmetic is reproduced exactly.
    const double x0 = (i % 250) / 1024.0, y0 = (i / 250) / 1024.0, x1 = x0 + 0.5, y1 = y0 + 0.25;
    char row[160];
    std::snprintf(row, sizeof row, "eeee000000000001,xclick,/m/mug,1,%.17g,%.17g,%.17g,%.17g,0,0,0,0,0\n", x0, x1,
                  y0, y1);
    rows += row;
    if (i % kEvery == 0) repeats += row;
    if (i % 1000 == 999) rows += repeats, repeats.clear();  // duplicates interleaved, not adjacent
    expected += format_label_line(3, x0 + (x1 - x0) / 2, y0 + (y1 - y0) / 2, x1 - x0, y1 - y0);
  }
  write_text(src / "validation-annotations-bbox.csv", rows);
  write_image(src / "validation" / "eeee000000000001.jpg", 32, 32);
  const auto t0 = std::chrono::steady_clock::now();
  const OpenImagesReport r = import_openimages(oi_options(src, out));
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("[ timing   ] %d boxes + %d duplicates on one image: %.2f s\n", kBoxes, kBoxes / kEvery, s);
  EXPECT_EQ(r.splits[0].rows, kBoxes + kBoxes / kEvery);
  EXPECT_EQ(r.splits[0].duplicate_boxes, kBoxes / kEvery);
  EXPECT_EQ(r.splits[0].boxes, kBoxes);
  EXPECT_EQ(read_text(out / "val/labels/eeee000000000001.txt"), expected);
  EXPECT_LT(s, 10.0) << "duplicate detection is not linear";
}

}  // namespace
}  // namespace auxft::datasets
