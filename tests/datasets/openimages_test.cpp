// The OpenImages importer on a hand-made OpenImages tree whose expected
// output is known line by line.
#include "datasets/openimages.h"

#include <gtest/gtest.h>

#include "data/yolo_dataset.h"
#include "openimages_test_util.h"

namespace auxft::datasets {
namespace {

using data::DataError;
using data::DataYaml;
using data::LabelOptions;
using data::PlaceMode;
using data::YoloDataset;
namespace fs = std::filesystem;

using testing::fresh_dir;
using testing::read_text;
using testing::truncate_file;
using testing::write_image;
using testing::write_text;

const char* const kHeader = testing::kOiHeader;
void write_descriptions(const fs::path& src) { testing::write_oi_descriptions(src); }
fs::path make_tree(const fs::path& root) { return testing::make_oi_tree(root); }
OpenImagesOptions options(const fs::path& src, const fs::path& out) { return testing::oi_options(src, out); }

TEST(OpenImages, RemapsFiltersAndWritesYoloLabels) {
  const auto root = fresh_dir();
  const fs::path src = make_tree(root), out = root / "out";
  const OpenImagesReport r = import_openimages(options(src, out));
  ASSERT_EQ(r.splits.size(), 1u);  // only validation has a CSV; the default splits skip the others
  const auto& v = r.splits[0];
  EXPECT_EQ(v.out_split, "val");
  EXPECT_EQ(v.rows, 8);
  EXPECT_EQ(v.depiction_dropped, 1);
  EXPECT_EQ(v.duplicate_boxes, 1);
  EXPECT_EQ(v.images, 2);
  EXPECT_EQ(v.boxes, 3);
  EXPECT_EQ(v.missing_images, 1);
  ASSERT_EQ(v.missing.size(), 1u);
  EXPECT_EQ(v.missing[0], "aaaa000000000004");
  EXPECT_EQ(read_text(out / "val" / "missing_images.txt"), "aaaa000000000004\n");
  EXPECT_EQ(v.per_class[3], 2);
  EXPECT_EQ(v.per_class[11], 1);
  EXPECT_EQ(v.linked + v.copied, 2);
  // w = XMax - XMin, cx = XMin + w/2, Python str(float) formatting (values
  // from python3: 0.1 + (0.5 - 0.1) / 2 == 0.30000000000000004).
  EXPECT_EQ(read_text(out / "val/labels/aaaa000000000001.txt"), "3 0.30000000000000004 0.4 0.4 0.39999999999999997\n3 0.5 0.25 1.0 0.5\n");
  EXPECT_EQ(read_text(out / "val/labels/aaaa000000000002.txt"), "11 0.5 0.75 0.5 0.5\n");
  EXPECT_TRUE(fs::exists(out / "val/images/aaaa000000000001.jpg"));
  EXPECT_FALSE(fs::exists(out / "val/images/aaaa000000000003.jpg"));  // no kept box
  EXPECT_EQ(r.remap_missing.size(), 56u - 3u);
  // The written dataset reads back with the 31 names.
  const DataYaml y = DataYaml::load((out / "data.yaml").string());
  ASSERT_EQ(y.names.size(), 31u);
  EXPECT_EQ(y.names[3], "mug");
  ASSERT_TRUE(y.has_split("val"));
  EXPECT_FALSE(y.has_split("train"));
  const auto ds = YoloDataset::from_yaml(y, "val", {LabelOptions{}, false, true, "val", {}});
  EXPECT_EQ(ds.size(), 2u);
  EXPECT_EQ(ds.class_counts()[3], 2);
  EXPECT_EQ(ds.stats().duplicates, 0);
}

TEST(OpenImages, SecondRunChangesNothingAndFillsInArrivedImages) {
  const auto root = fresh_dir();
  const fs::path src = make_tree(root), out = root / "out";
  import_openimages(options(src, out));
  const auto label = out / "val/labels/aaaa000000000001.txt";
  const auto t0 = fs::last_write_time(label);
  const auto yaml_t0 = fs::last_write_time(out / "data.yaml");
  const OpenImagesReport again = import_openimages(options(src, out));
  const auto& v = again.splits[0];
  EXPECT_EQ(v.linked + v.copied, 0);
  EXPECT_EQ(v.existing, 2);
  EXPECT_EQ(v.labels_written, 0);
  EXPECT_EQ(v.labels_unchanged, 2);
  EXPECT_EQ(fs::last_write_time(label), t0);
  EXPECT_EQ(fs::last_write_time(out / "data.yaml"), yaml_t0);
  EXPECT_EQ(read_text(label), "3 0.30000000000000004 0.4 0.4 0.39999999999999997\n3 0.5 0.25 1.0 0.5\n");  // not appended twice
  // The missing image arrives (in a CVDF-style shard folder): only it is added.
  write_image(src / "validation_a" / "aaaa000000000004.jpg", 32, 32);
  const OpenImagesReport third = import_openimages(options(src, out));
  EXPECT_EQ(third.splits[0].linked + third.splits[0].copied, 1);
  EXPECT_EQ(third.splits[0].missing_images, 0);
  EXPECT_FALSE(fs::exists(out / "val" / "missing_images.txt"));
  // No temp files are left behind.
  for (const auto& e : fs::recursive_directory_iterator(out))
    EXPECT_EQ(e.path().filename().string().find(".tmp."), std::string::npos) << e.path();
}

TEST(OpenImages, TruncatedSourceImageIsReportedAndSkipped) {
  const auto root = fresh_dir();
  const fs::path src = make_tree(root), out = root / "out";
  const fs::path cut = src / "validation" / "aaaa000000000002.jpg";
  truncate_file(cut, fs::file_size(cut) / 2);
  const OpenImagesReport r = import_openimages(options(src, out));
  const auto& v = r.splits[0];
  EXPECT_EQ(v.corrupt_images, 1);
  EXPECT_EQ(v.images, 1);
  EXPECT_EQ(v.per_class[11], 0);  // its ball box is not counted
  EXPECT_FALSE(fs::exists(out / "val/images/aaaa000000000002.jpg"));
  EXPECT_FALSE(fs::exists(out / "val/labels/aaaa000000000002.txt"));
  EXPECT_EQ(read_text(out / "val" / "corrupt_images.txt"),
            "aaaa000000000002: truncated JPEG (no end-of-image marker)\n");
}

TEST(OpenImages, CopyModeCopiesAndRequestedMissingSplitIsAnError) {
  const auto root = fresh_dir();
  const fs::path src = make_tree(root), out = root / "out";
  OpenImagesOptions o = options(src, out);
  o.place = PlaceMode::kCopy;
  o.splits = {"validation"};
  o.splits_given = true;
  EXPECT_EQ(import_openimages(o).splits[0].copied, 2);
  o.splits = {"train"};
  try {
    import_openimages(o);
    FAIL() << "no error";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("no annotation CSV for split 'train'"), std::string::npos) << e.what();
  }
}

TEST(OpenImages, MalformedRowIsReportedByLineNumber) {
  const auto root = fresh_dir();
  const fs::path src = root / "oi";
  write_descriptions(src);
  write_image(src / "validation" / "bbbb000000000001.jpg", 32, 32);
  const struct {
    const char* row;
    const char* why;
  } cases[] = {
      {"bbbb000000000001,xclick,/m/mug,1,0.1,0.5,0.2\n", "expected 13 fields, got 7"},
      {"bbbb000000000001,xclick,/m/mug,1,0.1,oops,0.2,0.6,0,0,0,0,0\n", "not all numbers"},
      {"bbbb000000000001,xclick,/m/mug,1,0.6,0.5,0.2,0.6,0,0,0,0,0\n", "min <= max"},
      {"bbbb000000000001,xclick,/m/mug,1,0.1,1.5,0.2,0.6,0,0,0,0,0\n", "not inside [0, 1]"},
      {"bbbb000000000001,xclick,/m/mug,1,0.1,0.5,0.2,0.6,0,0,0,yes,0\n", "IsDepiction is 'yes'"},
      {"../../etc/passwd,xclick,/m/mug,1,0.1,0.5,0.2,0.6,0,0,0,0,0\n", "bad ImageID"},
  };
  int n = 0;
  for (const auto& c : cases) {
    ++n;
    const fs::path csv = src / "validation-annotations-bbox.csv";
    write_text(csv, std::string(kHeader) + "bbbb000000000001,xclick,/m/mug,1,0.1,0.5,0.2,0.6,0,0,0,0,0\n" + c.row +
                        "bbbb000000000001,xclick,/m/cup,1,0.1,0.6,0.2,0.6,0,0,0,0,0\n");
    try {
      import_openimages(options(src, root / "out"));
      ADD_FAILURE() << "accepted " << c.row;
    } catch (const DataError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(csv.string() + ":3: "), std::string::npos) << msg;
      EXPECT_NE(msg.find(c.why), std::string::npos) << msg;
    }
    // A folder per case: an import of another CSV into the same one is refused.
    OpenImagesOptions lenient = options(src, root / testing::numbered("out_lenient", n));
    lenient.lenient = true;
    const OpenImagesReport r = import_openimages(lenient);
    EXPECT_EQ(r.splits[0].bad_rows, 1) << c.row;
    EXPECT_EQ(r.splits[0].boxes, 2) << c.row;  // the good rows around it are kept
  }
}

TEST(OpenImages, HeaderWithoutARequiredColumnIsAnError) {
  const auto root = fresh_dir();
  const fs::path src = root / "oi";
  write_descriptions(src);
  write_text(src / "test-annotations-bbox.csv", "ImageID,LabelName,XMin,XMax,YMin,YMax\n");
  try {
    import_openimages(options(src, root / "out"));
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("test-annotations-bbox.csv:1: header has no column 'IsDepiction'"),
              std::string::npos)
        << e.what();
  }
}

TEST(OpenImages, HeaderlessBoxableDescriptionsAndFiftyOneLayout) {
  const auto root = fresh_dir();
  const fs::path src = root / "fo";
  // FiftyOne: <split>/labels/detections.csv, <split>/data/<id>.jpg,
  // metadata/classes.csv without a header row.
  write_text(src / "metadata" / "classes.csv", "/m/mug,Mug\n/m/tb,Tennis ball\n");
  write_text(src / "validation" / "labels" / "detections.csv",
             std::string(kHeader) + "cccc000000000001,xclick,/m/tb,1,0.5,1.0,0.0,0.5,0,0,0,0,0\n");
  write_image(src / "validation" / "data" / "cccc000000000001.jpg", 40, 30);
  const OpenImagesReport r = import_openimages(options(src, root / "out"));
  ASSERT_EQ(r.splits.size(), 1u);
  EXPECT_EQ(r.splits[0].images, 1);
  EXPECT_EQ(read_text(root / "out/val/labels/cccc000000000001.txt"), "11 0.75 0.25 0.5 0.5\n");
}

}  // namespace
}  // namespace auxft::datasets
