// Hostile datasets (issue 15 items 1 and 7): data.yaml and image lists that
// point outside the dataset root, symlink loops in a scanned folder, and
// oversized yaml files and names lists. Every refusal names the file (and
// line) and the rule.
#include <gtest/gtest.h>

#include <chrono>
#include <string>

#include "data/files.h"
#include "data/names.h"
#include "data/yolo_dataset.h"
#include "tests/support/data_test_util.h"

namespace auxft::data {
namespace {

using testing::fresh_dir;
using testing::write_image;
using testing::write_text;

ScanOptions quiet_scan() {
  ScanOptions o;
  o.quiet = true;
  return o;
}

std::string load_error(const fs::path& yaml, const DataYamlOptions& opt = {}) {
  try {
    DataYaml::load(yaml.string(), opt);
  } catch (const DataError& e) {
    return e.what();
  }
  return "";
}

TEST(HostilePaths, InsideRootIsLexical) {
  EXPECT_TRUE(is_inside_root("/d/ds", "/d/ds"));
  EXPECT_TRUE(is_inside_root("/d/ds", "/d/ds/images/a.jpg"));
  EXPECT_TRUE(is_inside_root("/d/ds/", "/d/ds/images"));
  EXPECT_FALSE(is_inside_root("/d/ds", "/d/ds2/images"));  // a prefix of the name is not inside
  EXPECT_FALSE(is_inside_root("/d/ds", "/d"));
  EXPECT_FALSE(is_inside_root("/d/ds", "/etc/passwd"));
}

TEST(HostilePaths, DotDotSplitIsRefusedNamingFileLineAndFlag) {
  const auto dir = fresh_dir();
  write_text(dir / "ds/data.yaml", "path: .\ntrain: images/train\nval: ../../secret/images\nnames: [a]\n");
  const std::string msg = load_error(dir / "ds/data.yaml");
  EXPECT_NE(msg.find("data.yaml:3: split path '../../secret/images' is outside the dataset root"), std::string::npos)
      << msg;
  EXPECT_NE(msg.find("--allow-outside-root"), std::string::npos) << msg;
  // With the flag it loads, resolved as ultralytics does (relative to path:).
  const DataYaml y = DataYaml::load((dir / "ds/data.yaml").string(), {.allow_outside_root = true});
  ASSERT_EQ(y.split("val").size(), 1u);
  EXPECT_EQ(y.split("val")[0], (dir.parent_path() / "secret/images").lexically_normal());
}

TEST(HostilePaths, AbsoluteSplitOutsideRootRefusedInsideAccepted) {
  const auto dir = fresh_dir();
  write_text(dir / "ds/data.yaml", "train: /etc\nnames: [a]\n");
  EXPECT_NE(load_error(dir / "ds/data.yaml").find("data.yaml:1: split path '/etc' is outside the dataset root"),
            std::string::npos);
  // An absolute path under the root is fine; so is an absolute path: anywhere.
  write_text(dir / "ds/data.yaml",
             "path: " + (dir / "ds").string() + "\ntrain: " + (dir / "ds/images/train").string() + "\nnames: [a]\n");
  EXPECT_EQ(load_error(dir / "ds/data.yaml"), "");
}

TEST(HostilePaths, ImageListEntryOutsideRootIsRefusedNamingListLine) {
  const auto dir = fresh_dir();
  write_image(dir / "ds/images/a.jpg", 32, 32);
  write_image(dir / "other/images/b.jpg", 32, 32);
  write_text(dir / "ds/train.txt", "images/a.jpg\n../other/images/b.jpg\n");
  write_text(dir / "ds/data.yaml", "train: train.txt\nnames: [a]\n");
  const ScanOptions quiet = quiet_scan();
  const DataYaml y = DataYaml::load((dir / "ds/data.yaml").string());
  try {
    YoloDataset::from_yaml(y, "train", quiet);
    FAIL() << "no error";
  } catch (const DataError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("train.txt:2: image path '../other/images/b.jpg' is outside the dataset root"),
              std::string::npos)
        << msg;
  }
  const DataYaml allowed = DataYaml::load((dir / "ds/data.yaml").string(), {.allow_outside_root = true});
  EXPECT_EQ(YoloDataset::from_yaml(allowed, "train", quiet).size(), 2u);
}

TEST(HostilePaths, SymlinkInsideRootPointingOutIsFollowed) {
  // Documented: the check is lexical; a link the dataset owner made is theirs.
  const auto dir = fresh_dir();
  write_image(dir / "elsewhere/c.jpg", 32, 32);
  fs::create_directories(dir / "ds/images");
  fs::create_directory_symlink(dir / "elsewhere", dir / "ds/images/linked");
  write_text(dir / "ds/data.yaml", "train: images\nnames: [a]\n");
  const DataYaml y = DataYaml::load((dir / "ds/data.yaml").string());
  EXPECT_EQ(YoloDataset::from_yaml(y, "train", quiet_scan()).size(), 1u);
}

TEST(HostilePaths, SymlinkLoopInAScannedFolderDoesNotHang) {
  const auto dir = fresh_dir();
  write_image(dir / "images/a.jpg", 32, 32);
  write_image(dir / "images/sub/b.jpg", 32, 32);
  fs::create_directory_symlink(".", dir / "images/loop");          // a -> .
  fs::create_directory_symlink("..", dir / "images/sub/up");       // back to the parent
  const auto t0 = std::chrono::steady_clock::now();
  const auto images = list_images(dir / "images");
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(s, 5.0);
  ASSERT_EQ(images.size(), 2u);  // each real image once
  EXPECT_EQ(images[0].filename(), "a.jpg");
  EXPECT_EQ(images[1].filename(), "b.jpg");
}

TEST(HostileYaml, FileOverTheSizeLimitIsRefusedBeforeParsing) {
  const auto dir = fresh_dir();
  write_text(dir / "big.yaml", "names: [a]\n# " + std::string(kMaxYamlBytes, 'x') + "\n");
  const std::string msg = load_error(dir / "big.yaml");
  EXPECT_NE(msg.find("big.yaml: yaml file of "), std::string::npos) << msg;
  EXPECT_NE(msg.find("(limit 1048576)"), std::string::npos) << msg;
  EXPECT_THROW(read_names_yaml((dir / "big.yaml").string()), DataError);
}

TEST(HostileYaml, TooManyNamesAndTooLongANameAreRefused) {
  const auto dir = fresh_dir();
  std::string many = "names: [";
  for (long long i = 0; i <= kMaxNames; ++i) many += "a,";
  many += "b]\n";
  write_text(dir / "many.yaml", many);
  const std::string msg = load_error(dir / "many.yaml");
  EXPECT_NE(msg.find("many.yaml:1: 'names': 100002 names (limit 100000)"), std::string::npos) << msg;

  write_text(dir / "long.yaml", "names:\n  0: ok\n  1: " + std::string(kMaxNameBytes + 1, 'n') + "\n");
  const std::string msg2 = load_error(dir / "long.yaml");
  EXPECT_NE(msg2.find("long.yaml:3: 'names': a class name of 1025 bytes (limit 1024)"), std::string::npos) << msg2;
}

}  // namespace
}  // namespace auxft::data
