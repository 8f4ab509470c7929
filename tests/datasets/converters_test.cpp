// `auxft data perseg` (datasets/perseg_convert.h) on a small fixture in the
// raw PerSeg layout, the seeded episode draw, and the converters' output
// folder rules (datasets/convert_output.h). CORe50: converters_core50_test.cpp.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <sstream>

#include "data/yolo_dataset.h"
#include "datasets/convert_common.h"
#include "datasets/perseg_convert.h"
#include "personalize/eval_sets.h"
#include "tests/support/data_test_util.h"
#include "tests/support/error_message.h"

namespace auxft::datasets {
namespace {

using data::testing::fresh_dir;
using data::testing::numbered;
using data::testing::read_text;
using data::testing::write_text;
using auxft::testing::error_message;
namespace fs = std::filesystem;

constexpr int kW = 64, kH = 48;

// Image k of an object: a painted rectangle; its mask marks pixels
// x in [10 + k, 30 + k], y in [5, 20 + k] (inclusive) with 255.
void write_perseg_image(const fs::path& raw, const std::string& obj, int k) {
  const std::string nn = numbered("0", k);
  cv::Mat img(kH, kW, CV_8UC3, cv::Scalar(30, 60, 90));
  const cv::Rect r(10 + k, 5, 21, 16 + k);
  img(r).setTo(cv::Scalar(200, 180, 20));
  fs::create_directories(raw / "Images" / obj);
  fs::create_directories(raw / "Annotations" / obj);
  ASSERT_TRUE(cv::imwrite((raw / "Images" / obj / (nn + ".jpg")).string(), img));
  cv::Mat mask(kH, kW, CV_8UC3, cv::Scalar(0, 0, 0));
  mask(r).setTo(cv::Scalar(255, 255, 255));
  ASSERT_TRUE(cv::imwrite((raw / "Annotations" / obj / (nn + ".png")).string(), mask));
}

// backpack (fine 0 -> coarse 13), can (5 -> 10), teapot (33 -> 20) in the
// reference's perseg.yaml, 3 images each; red_cartoon is not listed there.
fs::path make_perseg(const fs::path& root) {
  const fs::path raw = root / "PerSeg";
  for (const char* obj : {"backpack", "can", "teapot", "red_cartoon"})
    for (int k = 0; k < 3; ++k) write_perseg_image(raw, obj, k);
  // teapot 02: one extra foreground pixel at (60, 40) that only the blue
  // channel marks: foreground is any channel != 0.
  const fs::path m = raw / "Annotations/teapot/02.png";
  cv::Mat mask = cv::imread(m.string(), cv::IMREAD_COLOR);
  mask.at<cv::Vec3b>(40, 60) = cv::Vec3b(1, 0, 0);
  cv::imwrite(m.string(), mask);
  return raw;
}

PerSegConvertOptions options(const fs::path& src, const fs::path& out) {
  PerSegConvertOptions o;
  o.src = src.string();
  o.out = out.string();
  o.episodes = 4;
  o.seed = 3;
  o.quiet = true;
  return o;
}

std::vector<double> row_values(const std::string& text) {
  std::istringstream in(text);
  std::vector<double> v;
  for (double x; in >> x;) v.push_back(x);
  return v;
}

void expect_row(const fs::path& label, int cls, double x0, double y0, double x1, double y1) {
  const std::vector<double> v = row_values(read_text(label));
  ASSERT_EQ(v.size(), 5u) << label;
  EXPECT_EQ(v[0], cls) << label;
  EXPECT_NEAR(v[1], (x0 + x1) / 2 / kW, 1e-6) << label;
  EXPECT_NEAR(v[2], (y0 + y1) / 2 / kH, 1e-6) << label;
  EXPECT_NEAR(v[3], (x1 - x0) / kW, 1e-6) << label;
  EXPECT_NEAR(v[4], (y1 - y0) / kH, 1e-6) << label;
}

TEST(PerSegConvert, BoxesFromMasksWithTheReferenceFineIds) {
  const auto root = fresh_dir();
  const fs::path out = root / "out";
  const PerSegConvertReport r = convert_perseg(options(make_perseg(root), out));
  EXPECT_EQ(r.objects, 3);
  EXPECT_EQ(r.images, 9);
  EXPECT_EQ(r.skipped_objects, std::vector<std::string>{"red_cartoon"});
  EXPECT_EQ(r.write.output_state, "new");
  // Pixels x in [10 + k, 30 + k] cover [10 + k, 31 + k) in box coordinates.
  expect_row(out / "labels/backpack_00.txt", 0, 10, 5, 31, 21);
  expect_row(out / "labels/can_01.txt", 5, 11, 5, 32, 22);
  expect_row(out / "labels/teapot_02.txt", 33, 12, 5, 61, 41);  // the blue-only pixel counts
  EXPECT_TRUE(fs::is_regular_file(out / "images/can_01.jpg"));
  EXPECT_FALSE(fs::exists(out / "images/red_cartoon_00.jpg"));

  const data::DataYaml y = data::DataYaml::load((out / "data.yaml").string());
  EXPECT_EQ(y.fine_names.size(), 39u);
  EXPECT_EQ(y.fine_names[5], "can");
  EXPECT_EQ(y.coarse_names.size(), 31u);
  EXPECT_EQ(y.idmap.at(0), 13);
  EXPECT_EQ(y.idmap.at(5), 10);
  EXPECT_EQ(y.idmap.at(33), 20);
}

TEST(PerSegConvert, EpisodesHoldOneSupportPerObjectAndTheRestAsQueries) {
  const auto root = fresh_dir();
  const fs::path out = root / "out";
  convert_perseg(options(make_perseg(root), out));
  const nlohmann::json eps = nlohmann::json::parse(read_text(out / "episodes.json"));
  ASSERT_EQ(eps.size(), 4u);
  std::set<std::string> supports;
  for (const auto& ep : eps) {
    const auto train = ep.at("train").get<std::vector<std::string>>();
    const auto val = ep.at("val").get<std::vector<std::string>>();
    ASSERT_EQ(train.size(), 3u);
    ASSERT_EQ(val.size(), 6u);
    // Objects in fine-id order: backpack, can, teapot.
    EXPECT_EQ(train[0].rfind("backpack_", 0), 0u);
    EXPECT_EQ(train[1].rfind("can_", 0), 0u);
    EXPECT_EQ(train[2].rfind("teapot_", 0), 0u);
    std::set<std::string> all(train.begin(), train.end());
    all.insert(val.begin(), val.end());
    EXPECT_EQ(all.size(), 9u);  // disjoint and covering every image
    for (const auto& n : all) EXPECT_TRUE(fs::is_regular_file(out / "images" / n)) << n;
    supports.insert(train.begin(), train.end());
  }
  EXPECT_GT(supports.size(), 3u);  // the support changes between episodes

  // The loader reads the output: meta from out/data.yaml, the listed images.
  personalize::EvalSetOptions eo;
  eo.kind = personalize::EvalSetKind::kPerSeg;
  eo.root = out.string();
  eo.scan.quiet = true;
  const personalize::EvalSet set = personalize::EvalSet::open(eo);
  EXPECT_EQ(set.episodes_in_file(), 4);
  const personalize::Episode e = set.episode(1);
  ASSERT_EQ(e.support.size(), 3u);
  EXPECT_EQ(e.query.size(), 6u);
  const auto& s = (*set.support_set())[static_cast<size_t>(e.support[1])];
  ASSERT_EQ(s.boxes.size(), 1u);
  EXPECT_EQ(s.boxes[0].cls, 5);  // can
  EXPECT_EQ(fs::path(s.image).filename().string(), eps[1]["train"][1].get<std::string>());
}

TEST(PerSegConvert, SameSeedSameFilesAndARerunWritesNothing) {
  const auto root = fresh_dir();
  const fs::path raw = make_perseg(root), out = root / "out", other = root / "other";
  convert_perseg(options(raw, out));
  const std::string first = read_text(out / "episodes.json");
  const PerSegConvertReport again = convert_perseg(options(raw, out));
  EXPECT_EQ(again.write.output_state, "resumed");
  EXPECT_EQ(again.write.files_written, 0);
  EXPECT_EQ(read_text(out / "episodes.json"), first);
  PerSegConvertOptions o = options(raw, other);
  o.seed = 4;
  convert_perseg(o);
  EXPECT_NE(read_text(other / "episodes.json"), first);
}

TEST(PerSegConvert, ResumeRemovesTheFilesOfImagesNoLongerInTheDownload) {
  const auto root = fresh_dir();
  const fs::path raw = make_perseg(root), out = root / "out";
  convert_perseg(options(raw, out));
  fs::remove(raw / "Images/can/02.jpg");
  const PerSegConvertReport r = convert_perseg(options(raw, out));
  EXPECT_EQ(r.write.output_state, "resumed");
  EXPECT_EQ(r.write.files_removed, 2);
  EXPECT_FALSE(fs::exists(out / "images/can_02.jpg"));
  EXPECT_FALSE(fs::exists(out / "labels/can_02.txt"));
  EXPECT_EQ(read_text(out / "episodes.json").find("can_02"), std::string::npos);
}

TEST(PerSegConvert, BadMasksAreErrorsNamingTheFileAndLeaveNoOutput) {
  const auto root = fresh_dir();
  const fs::path raw = make_perseg(root), out = root / "out";
  const fs::path empty_mask = raw / "Annotations/can/01.png";
  cv::imwrite(empty_mask.string(), cv::Mat(kH, kW, CV_8UC3, cv::Scalar(0, 0, 0)));
  std::string msg = error_message<data::DataError>([&] { convert_perseg(options(raw, out)); });
  EXPECT_NE(msg.find(empty_mask.string() + ": the mask has no foreground pixels"), std::string::npos) << msg;
  EXPECT_FALSE(fs::exists(out));

  cv::imwrite(empty_mask.string(), cv::Mat(kH / 2, kW, CV_8UC3, cv::Scalar(255, 255, 255)));
  msg = error_message<data::DataError>([&] { convert_perseg(options(raw, out)); });
  EXPECT_NE(msg.find(empty_mask.string() + ": mask is 64x24 but its image"), std::string::npos) << msg;

  fs::remove(empty_mask);
  msg = error_message<data::DataError>([&] { convert_perseg(options(raw, out)); });
  EXPECT_NE(msg.find(empty_mask.string() + ": the mask of"), std::string::npos) << msg;

  fs::remove_all(raw / "Annotations/can");
  msg = error_message<data::DataError>([&] { convert_perseg(options(raw, out)); });
  EXPECT_NE(msg.find((raw / "Annotations/can").string() + ": the masks folder of object 'can' is missing"),
            std::string::npos)
      << msg;
  EXPECT_FALSE(fs::exists(out));

  msg = error_message<data::DataError>([&] { convert_perseg(options(root / "nothing", out)); });
  EXPECT_NE(msg.find("no PerSeg Images folder"), std::string::npos) << msg;
}

TEST(PerSegConvert, RefusesAForeignFolderAndOtherInputsUnlessReplace) {
  const auto root = fresh_dir();
  const fs::path raw = make_perseg(root), out = root / "out";
  write_text(root / "foreign/notes.txt", "mine\n");
  std::string msg = error_message<data::DataError>([&] { convert_perseg(options(raw, root / "foreign")); });
  EXPECT_NE(msg.find("was not made by `auxft data perseg`"), std::string::npos) << msg;
  EXPECT_EQ(read_text(root / "foreign/notes.txt"), "mine\n");

  convert_perseg(options(raw, out));
  write_text(out / "images/mine.jpg", "not the converter's");
  PerSegConvertOptions o = options(raw, out);
  o.seed = 5;
  o.max_images = 2;
  msg = error_message<data::DataError>([&] { convert_perseg(o); });
  EXPECT_NE(msg.find("seed 3 -> 5"), std::string::npos) << msg;
  EXPECT_NE(msg.find("max_images 0 -> 2"), std::string::npos) << msg;
  o.replace = true;
  const PerSegConvertReport r = convert_perseg(o);
  EXPECT_EQ(r.write.output_state, "replaced");
  EXPECT_EQ(r.images, 6);
  EXPECT_FALSE(fs::exists(out / "images/can_02.jpg"));
  EXPECT_EQ(read_text(out / "images/mine.jpg"), "not the converter's");
}

TEST(EpisodeDraw, SupportAndQueriesAreDisjointSortedAndUniform) {
  std::vector<int> support_hits(6, 0);
  for (int e = 0; e < 600; ++e) {
    const EpisodeDraw d = draw_episode(0, 1, e, 2, 6, 3);
    ASSERT_EQ(d.support.size(), 1u);
    ASSERT_EQ(d.query.size(), 3u);
    EXPECT_TRUE(std::is_sorted(d.query.begin(), d.query.end()));
    for (size_t q : d.query) EXPECT_NE(q, d.support[0]);
    ++support_hits[d.support[0]];
  }
  for (int h : support_hits) EXPECT_NEAR(h, 100, 40);  // 600 draws of 1 in 6
  // Keyed by (seed, shots, episode, class): the same key, the same draw.
  EXPECT_EQ(draw_episode(7, 5, 3, 1, 20, 0).support, draw_episode(7, 5, 3, 1, 20, 0).support);
  EXPECT_EQ(draw_episode(7, 5, 3, 1, 20, 0).query.size(), 15u);  // 0 = all the rest
}

}  // namespace
}  // namespace auxft::datasets
