// issue 14 items 5-6 through the CLI (child processes): personalize enroll by
// coarse name, from a label file + names yaml (the yaml's coarse class, not
// the detector's guess), from a box or a crop, no silent default name;
// personalize list / remove / rename; detect and personalize detect on a
// folder, a glob, a list file and a video, --classes, --save-crop, --save-txt.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "nn/safetensors.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"
#include "tests/apps/cli_run.h"
#include "tests/support/temp_dirs.h"
#include "tests/support/tiny_models.h"

namespace {

namespace fs = std::filesystem;
using auxft::testing::CliRun;
using auxft::testing::run_cli;

fs::path fresh_dir(const std::string& name) { return auxft::testing::fresh_process_temp_dir("auxft_pcli_" + name); }

// The tiny yolov8n of tests/support/tiny_models.h (classes "cat", "dog").
fs::path write_model(const fs::path& dir) { return auxft::testing::write_tiny_detector(dir); }

cv::Mat picture(int shade = 0) {
  cv::Mat img(48, 64, CV_8UC3, cv::Scalar(40 + shade, 90, 160));
  img(cv::Rect(30, 10, 28, 30)).setTo(cv::Scalar(0, 0, 255));
  return img;
}

std::string text(const fs::path& p) {
  std::ifstream in(p);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

std::vector<std::string> lines(const std::string& s) {
  std::vector<std::string> out;
  std::istringstream in(s);
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

struct Fixture {
  fs::path dir, model, store;
  std::vector<std::string> enroll(std::vector<std::string> extra) const {
    std::vector<std::string> a = {"personalize", "enroll", "--model", model.string(), "--store", store.string(),
                                  "--features", "last", "--imgsz", "64", "--threads", "1"};
    a.insert(a.end(), extra.begin(), extra.end());
    return a;
  }
  std::vector<std::string> store_cmd(std::vector<std::string> a) const {
    a.insert(a.begin() + 1, {"--store", store.string()});
    a.insert(a.begin(), "personalize");
    return a;
  }
};

Fixture make_fixture(const std::string& name) {
  Fixture f{fresh_dir(name), {}, {}};
  f.model = write_model(f.dir);
  f.store = f.dir / "store.json";
  EXPECT_TRUE(cv::imwrite((f.dir / "a.png").string(), picture()));
  return f;
}

TEST(PersonalizeCli, EnrollByCoarseNameFromLabelsAndYamlAndFromACrop) {
  const Fixture f = make_fixture("enroll");
  const std::string img = (f.dir / "a.png").string();
  CliRun r = run_cli(f.enroll({"--image", img, "--box", "8,8,40,40", "--name", "my dog", "--coarse", "dog"}), f.dir);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("enrolled 'my dog' (fine 0, coarse 1 dog from --coarse), 1 vector(s)"), std::string::npos)
      << r.output;
  // A POD-style yaml: fine 0 'mug2' -> coarse id 2 'dog' (the yaml's numbering; the model's dog is 1).
  // The detector never scores dog, so coarse 1 can only come from the yaml.
  std::ofstream(f.dir / "data.yaml") << "fine_names: [mug2]\ncoarse_names: [bird, cat, dog]\nidmap: {0: 2}\n";
  std::ofstream(f.dir / "mug2_0.txt") << "0 0.5 0.5 0.5 0.6\n";
  r = run_cli(f.enroll({"--image", img, "--labels", (f.dir / "mug2_0.txt").string(), "--fine-names",
                        (f.dir / "data.yaml").string()}),
              f.dir);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("enrolled 'mug2' (fine 1, coarse 1 dog from " + (f.dir / "data.yaml").string()),
            std::string::npos)
      << r.output;
  // A crop: no --box, the whole image is the box.
  r = run_cli(f.enroll({"--image", img, "--name", "crop", "--coarse", "1"}), f.dir);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("enrolled 'crop' (fine 2, coarse 1 dog from --coarse)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("3 instance(s)"), std::string::npos) << r.output;
  // No name: an error, and the store is not touched.
  const std::string before = text(f.store);
  r = run_cli(f.enroll({"--image", img, "--box", "8,8,40,40", "--coarse", "dog"}), f.dir);
  EXPECT_FALSE(r.signalled);
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("name the instance with --name"), std::string::npos) << r.output;
  r = run_cli(f.enroll({"--image", img, "--labels", (f.dir / "mug2_0.txt").string()}), f.dir);
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("pass --fine-names data.yaml for their names"), std::string::npos) << r.output;
  r = run_cli(f.enroll({"--image", img, "--box", "8,8,40,40", "--name", "x", "--coarse", "cow"}), f.dir);
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("--coarse 'cow': not a class of the model (0 cat, 1 dog)"), std::string::npos) << r.output;
  EXPECT_EQ(text(f.store), before);
}

TEST(PersonalizeCli, ListRemoveRenameRoundTrip) {
  const Fixture f = make_fixture("store");
  const std::string img = (f.dir / "a.png").string();
  for (const char* name : {"my cat", "old cat", "my cat"})
    ASSERT_EQ(run_cli(f.enroll({"--image", img, "--box", "8,8,40,40", "--name", name, "--coarse", "cat"}), f.dir).code,
              0);
  CliRun r = run_cli(f.store_cmd({"list"}), f.dir);
  ASSERT_EQ(r.code, 0) << r.output;
  std::vector<std::string> l = lines(r.output);
  ASSERT_EQ(l.size(), 4u) << r.output;
  EXPECT_EQ(l[0], f.store.string() + ": 2 instance(s), last features, dim 256");
  EXPECT_EQ(l[1].rfind("  name     coarse  shots  enrolled", 0), 0u) << l[1];
  EXPECT_EQ(l[2].rfind("  my cat   0 cat       2  20", 0), 0u) << l[2];
  EXPECT_EQ(l[3].rfind("  old cat  0 cat       1  20", 0), 0u) << l[3];
  r = run_cli(f.store_cmd({"rename", "--name", "old cat", "--to", "tabby"}), f.dir);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("renamed 'old cat' to 'tabby'; 2 instance(s) left"), std::string::npos) << r.output;
  r = run_cli(f.store_cmd({"remove", "--name", "my cat"}), f.dir);
  ASSERT_EQ(r.code, 0) << r.output;
  r = run_cli(f.store_cmd({"list"}), f.dir);
  l = lines(r.output);
  ASSERT_EQ(l.size(), 3u) << r.output;
  EXPECT_EQ(l[2].rfind("  tabby  0 cat       1  20", 0), 0u) << l[2];
  // Errors name the store and what is in it; the file is unchanged.
  const std::string before = text(f.store);
  r = run_cli(f.store_cmd({"remove", "--name", "my cat"}), f.dir);
  EXPECT_NE(r.code, 0);
  EXPECT_NE(r.output.find(f.store.string() + ": no instance 'my cat' (instances: 'tabby')"), std::string::npos)
      << r.output;
  EXPECT_EQ(text(f.store), before);
  r = run_cli({"personalize", "remove", "--store", (f.dir / "none.json").string(), "--name", "x"}, f.dir);
  EXPECT_NE(r.output.find("none.json: no such prototype store"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(f.dir / "none.json"));
}

// A 4-frame video of the picture; false when this OpenCV cannot write mp4v.
bool write_video(const fs::path& p) {
  cv::VideoWriter w(p.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), 5, cv::Size(64, 48));
  if (!w.isOpened()) return false;
  for (int i = 0; i < 4; ++i) w.write(picture(10 * i));
  return true;
}

int video_frames(const fs::path& p) {
  cv::VideoCapture cap(p.string());
  int n = 0;
  for (cv::Mat m; cap.read(m);) ++n;
  return n;
}

TEST(PersonalizeCli, DetectSourcesClassesCropsAndVideo) {
  const Fixture f = make_fixture("sources");
  fs::create_directories(f.dir / "imgs");
  ASSERT_TRUE(cv::imwrite((f.dir / "imgs" / "a.jpg").string(), picture()));
  ASSERT_TRUE(cv::imwrite((f.dir / "imgs" / "b.jpg").string(), picture(30)));
  ASSERT_TRUE(cv::imwrite((f.dir / "imgs" / "c.png").string(), picture(60)));
  std::ofstream(f.dir / "list.txt") << "imgs/c.png\nimgs/a.jpg\n";
  const bool have_video = write_video(f.dir / "v.mp4");
  auto detect = [&](const std::string& source, const std::string& out, std::vector<std::string> extra = {}) {
    std::vector<std::string> a = {"detect", "--weights", f.model.string(), "--source", source, "--imgsz", "64",
                                  "--out", (f.dir / out).string(), "--threads", "1"};
    a.insert(a.end(), extra.begin(), extra.end());
    return run_cli(a, f.dir);
  };
  // A quoted glob: only the .jpg files.
  CliRun r = detect((f.dir / "imgs" / "*.jpg").string(), "glob", {"--save-crop"});
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(f.dir / "glob" / "a.jpg") && fs::exists(f.dir / "glob" / "b.jpg"));
  EXPECT_FALSE(fs::exists(f.dir / "glob" / "c.png"));
  const auto boxes_a = lines(text(f.dir / "glob" / "labels" / "a.txt")).size();
  ASSERT_GT(boxes_a, 0u) << "nothing detected: the crop check would be vacuous";
  EXPECT_TRUE(fs::exists(f.dir / "glob" / "crops" / "cat" / "a.jpg"));
  if (boxes_a > 1) EXPECT_TRUE(fs::exists(f.dir / "glob" / "crops" / "cat" / "a2.jpg"));
  EXPECT_FALSE(fs::exists(f.dir / "glob" / "crops" / "cat" / ("a" + std::to_string(boxes_a + 1) + ".jpg")));
  // A list file (relative to its folder), in its order.
  r = detect((f.dir / "list.txt").string(), "list");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_LT(r.output.find("image 1/2 " + (f.dir / "imgs/c.png").string()), r.output.find("image 2/2 "));
  EXPECT_TRUE(fs::exists(f.dir / "list" / "c.png") && fs::exists(f.dir / "list" / "a.jpg"));
  // --classes 1: the class that never scores, so nothing is kept.
  r = detect((f.dir / "imgs").string(), "classes", {"--classes", "1"});
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(text(f.dir / "classes" / "labels" / "a.txt"), "");
  EXPECT_EQ(lines(text(f.dir / "glob" / "labels" / "a.txt")).size(), boxes_a);
  if (!have_video) GTEST_SKIP() << "this OpenCV cannot write an mp4v video: the video source is not tested";
  r = detect((f.dir / "v.mp4").string(), "video");
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("video 1/1 (frame 4/4) "), std::string::npos) << r.output;
  EXPECT_EQ(video_frames(f.dir / "video" / "v.mp4"), 4);
  for (int i = 1; i <= 4; ++i) EXPECT_TRUE(fs::exists(f.dir / "video" / "labels" / ("v_" + std::to_string(i) + ".txt")));
}

TEST(PersonalizeCli, PersonalDetectDrawsNamesAndSavesTxt) {
  const Fixture f = make_fixture("save_txt");
  const std::string img = (f.dir / "a.png").string();
  ASSERT_EQ(run_cli(f.enroll({"--image", img, "--box", "30,10,58,40", "--name", "my cat", "--coarse", "cat"}), f.dir).code, 0);
  std::ofstream(f.dir / "list.txt") << "a.png\n";
  const bool have_video = write_video(f.dir / "v.mp4");
  if (have_video) std::ofstream(f.dir / "list.txt", std::ios::app) << "v.mp4\n";
  const fs::path out = f.dir / "out";
  CliRun r = run_cli({"personalize", "detect", "--model", f.model.string(), "--store", f.store.string(), "--source",
                      (f.dir / "list.txt").string(), "--imgsz", "64", "--out", out.string(), "--save-txt", "--save-crop",
                      "--line-width", "1", "--threads", "1"},
                     f.dir);
  ASSERT_EQ(r.code, 0) << r.output;
  const std::vector<std::string> rows = lines(text(out / "labels" / "a.txt"));
  ASSERT_GT(rows.size(), 0u) << r.output;
  for (const std::string& row : rows) {
    // class cx cy w h conf kind fine score name
    std::istringstream in(row);
    int cls = -1, fine = -2;
    double cx, cy, w, h, conf, score;
    std::string kind, name;
    in >> cls >> cx >> cy >> w >> h >> conf >> kind >> fine >> score;
    std::getline(in >> std::ws, name);
    EXPECT_EQ(cls, 0) << row;
    EXPECT_GT(conf, 0.25) << row;
    EXPECT_EQ(kind, "personal") << row;  // every cat is "my cat": the one instance of its coarse class
    EXPECT_EQ(fine, 0) << row;
    EXPECT_TRUE(score > -1.0001 && score < 1.0001) << row;
    EXPECT_EQ(name, "my cat") << row;
    EXPECT_TRUE(cx > 0 && cx < 1 && w > 0 && w <= 1) << row;
  }
  EXPECT_NE(r.output.find("a.png: my cat 0."), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(" (match);"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(out / "a.png"));
  EXPECT_TRUE(fs::exists(out / "crops" / "my cat" / "a.jpg"));
  if (!have_video) GTEST_SKIP() << "this OpenCV cannot write an mp4v video: the video source is not tested";
  EXPECT_EQ(video_frames(out / "v.mp4"), 4);
  EXPECT_TRUE(fs::exists(out / "labels" / "v_4.txt"));
}

}  // namespace
