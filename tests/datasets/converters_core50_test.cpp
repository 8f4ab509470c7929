// `auxft data core50` (datasets/core50_convert.h) on a small fixture in the
// raw CORe50 layout: core50_350x350/sN/oM/C_SS_OO_FFF.png + bbox/sN/CropC_oM.txt.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <sstream>

#include "data/yolo_dataset.h"
#include "datasets/core50_convert.h"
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

constexpr double kS = 350;

std::string frame_name(int s, int o, int f) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "C_%02d_%02d_%03d.png", s, o, f);
  return buf;
}

void write_frame(const fs::path& p, int size = 350) {
  fs::create_directories(p.parent_path());
  ASSERT_TRUE(cv::imwrite(p.string(), cv::Mat(size, size, CV_8UC3, cv::Scalar(20, 40, 60))));
}

// Sessions s1, s2; objects o1 (plug1: fine 0 -> coarse 6) and o6 (phone1:
// 5 -> 7), frames 000-003 each. s1/o1: frame 001's box starts at -1 (clipped
// to 0), 002's runs past the right and bottom edges, 003 has no box line.
// o6's box files are zero-padded (CropC_o06.txt). A depth frame is ignored.
fs::path make_core50(const fs::path& root) {
  const fs::path img = root / "core50_350x350", bbox = root / "bbox";
  for (int s : {1, 2})
    for (int o : {1, 6}) {
      std::string lines;
      for (int f = 0; f < 4; ++f) {
        write_frame(img / numbered("s", s) / numbered("o", o) / frame_name(s, o, f));
        if (s == 1 && o == 1 && f == 1) lines += "Color001: -1 -1 126 126\n";
        else if (s == 1 && o == 1 && f == 2) lines += "Color002: 300 250 427 377\r\n";
        else if (s == 1 && o == 1 && f == 3) lines += "\n";
        else lines += numbered("Color00", f) + ": " + std::to_string(10 + f) + " 20 " + std::to_string(137 + f) + " 147\n";
      }
      const std::string file = o == 6 ? "CropC_o06.txt" : "CropC_o1.txt";
      write_text(bbox / numbered("s", s) / file, lines);
    }
  write_frame(img / "s1/o1/D_01_01_000.png");
  return root;
}

Core50ConvertOptions options(const fs::path& src, const fs::path& out) {
  Core50ConvertOptions o;
  o.src = src.string();
  o.out = out.string();
  o.episodes = 3;
  o.queries = 2;
  o.seed = 11;
  o.quiet = true;
  return o;
}

void expect_row(const fs::path& label, int cls, double x0, double y0, double x1, double y1) {
  std::istringstream in(read_text(label));
  std::vector<double> v;
  for (double x; in >> x;) v.push_back(x);
  ASSERT_EQ(v.size(), 5u) << label;
  EXPECT_EQ(v[0], cls) << label;
  EXPECT_NEAR(v[1], (x0 + x1) / 2 / kS, 1e-6) << label;
  EXPECT_NEAR(v[2], (y0 + y1) / 2 / kS, 1e-6) << label;
  EXPECT_NEAR(v[3], (x1 - x0) / kS, 1e-6) << label;
  EXPECT_NEAR(v[4], (y1 - y0) / kS, 1e-6) << label;
}

TEST(Core50Convert, BoxesFromTheBboxFilesClippedToTheFrame) {
  const auto root = fresh_dir();
  const fs::path out = root / "out";
  const Core50ConvertReport r = convert_core50(options(make_core50(root), out));
  EXPECT_EQ(r.sessions, 2);
  EXPECT_EQ(r.objects, 2);
  EXPECT_EQ(r.frames, 15);
  EXPECT_EQ(r.no_box, 1);
  const fs::path labels = out / "train/labels";
  // Inclusive corners [10, 137] cover [10, 138) in box coordinates.
  expect_row(labels / "C_01_01_000.txt", 0, 10, 20, 138, 148);
  expect_row(labels / "C_01_01_001.txt", 0, 0, 0, 127, 127);
  expect_row(labels / "C_01_01_002.txt", 0, 300, 250, 350, 350);
  expect_row(labels / "C_02_06_003.txt", 5, 13, 20, 141, 148);
  EXPECT_FALSE(fs::exists(labels / "C_01_01_003.txt"));
  EXPECT_FALSE(fs::exists(out / "train/images/C_01_01_003.png"));
  EXPECT_FALSE(fs::exists(out / "train/images/D_01_01_000.png"));
  EXPECT_TRUE(fs::is_regular_file(out / "train/images/C_02_06_003.png"));

  const data::DataYaml y = data::DataYaml::load((out / "data.yaml").string());
  EXPECT_EQ(y.fine_names.size(), 50u);
  EXPECT_EQ(y.fine_names[5], "phone1");
  EXPECT_EQ(y.idmap.at(0), 6);
  EXPECT_EQ(y.idmap.at(5), 7);
}

TEST(Core50Convert, EpisodeFilesPerShotReadByTheLoader) {
  const auto root = fresh_dir();
  const fs::path out = root / "out";
  convert_core50(options(make_core50(root), out));
  for (int shots : {1, 5}) {
    const nlohmann::json eps = nlohmann::json::parse(read_text(out / (numbered("episodes_", shots) + "shot.json")));
    ASSERT_EQ(eps.size(), 3u);
    for (const auto& ep : eps) {
      const auto train = ep.at("train").get<std::vector<std::string>>();
      const auto val = ep.at("val").get<std::vector<std::string>>();
      ASSERT_EQ(train.size(), 2u * static_cast<size_t>(shots));
      ASSERT_EQ(val.size(), 4u);  // 2 queries per object
      std::set<std::string> all(train.begin(), train.end());
      all.insert(val.begin(), val.end());
      EXPECT_EQ(all.size(), train.size() + val.size());
      // Object o1 first: its frames are C_SS_01_*.
      for (int i = 0; i < shots; ++i) EXPECT_EQ(train[static_cast<size_t>(i)].substr(5, 3), "01_") << train[i];
      EXPECT_EQ(train.back().substr(5, 3), "06_");
      for (const auto& n : all) EXPECT_TRUE(fs::is_regular_file(out / "train/images" / n)) << n;
    }
    personalize::EvalSetOptions eo;
    eo.kind = personalize::EvalSetKind::kCORe50;
    eo.root = out.string();
    eo.support = shots;
    eo.scan.quiet = true;
    const personalize::EvalSet set = personalize::EvalSet::open(eo);
    EXPECT_EQ(set.episodes_in_file(), 3);
    const personalize::Episode e = set.episode(2);
    ASSERT_EQ(e.support.size(), 2u * static_cast<size_t>(shots));
    EXPECT_EQ((*set.support_set())[static_cast<size_t>(e.support.back())].boxes.at(0).cls, 5);
  }
}

TEST(Core50Convert, SessionsFrameStepAndMaxFramesSubsample) {
  const auto root = fresh_dir();
  make_core50(root);
  Core50ConvertOptions o = options(root, root / "out");
  o.sessions = {2};
  o.frame_step = 2;
  o.shots = {1};
  Core50ConvertReport r = convert_core50(o);
  EXPECT_EQ(r.frames, 4);  // frames 000 and 002 of o1 and o6
  EXPECT_TRUE(fs::exists(root / "out/train/images/C_02_06_002.png"));
  EXPECT_FALSE(fs::exists(root / "out/train/images/C_02_06_001.png"));
  EXPECT_FALSE(fs::exists(root / "out/episodes_5shot.json"));
  o.out = (root / "out2").string();
  o.sessions = {};
  o.frame_step = 1;
  o.max_frames = 2;
  r = convert_core50(o);
  EXPECT_EQ(r.frames, 8);
  EXPECT_TRUE(fs::exists(root / "out2/train/images/C_01_06_001.png"));
  EXPECT_FALSE(fs::exists(root / "out2/train/images/C_01_06_002.png"));
  // A rerun of the same conversion writes nothing.
  EXPECT_EQ(convert_core50(o).write.files_written, 0);
}

TEST(Core50Convert, BadInputsAreErrorsNamingTheFile) {
  const auto root = fresh_dir();
  make_core50(root);
  const fs::path out = root / "out", bfile = root / "bbox/s2/CropC_o1.txt";
  write_text(bfile, "Color000: 1 2 3 4\nColor001: 1 2 three 4\n");
  std::string msg = error_message<data::DataError>([&] { convert_core50(options(root, out)); });
  EXPECT_NE(msg.find(bfile.string() + ":2: expected 'Color<frame>: xmin ymin xmax ymax'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("three"), std::string::npos) << msg;
  write_text(bfile, "Color000: 5 2 3 4\n");
  msg = error_message<data::DataError>([&] { convert_core50(options(root, out)); });
  EXPECT_NE(msg.find(bfile.string() + ":1: box has min > max"), std::string::npos) << msg;
  fs::remove(bfile);
  msg = error_message<data::DataError>([&] { convert_core50(options(root, out)); });
  EXPECT_NE(msg.find(bfile.string() + ": the box file of session 2, object 1 is missing"), std::string::npos) << msg;
  EXPECT_FALSE(fs::exists(out));

  const auto root2 = fresh_dir("_names");
  make_core50(root2);
  const fs::path wrong = root2 / "core50_350x350/s1/o6/C_02_06_009.png";
  write_frame(wrong);
  msg = error_message<data::DataError>([&] { convert_core50(options(root2, out)); });
  EXPECT_NE(msg.find(wrong.string() + ": a colour frame in s1/o6 must be named C_01_06_FFF.png"), std::string::npos)
      << msg;
  fs::remove(wrong);
  const fs::path small = root2 / "core50_350x350/s1/o6/C_01_06_000.png";
  write_frame(small, 128);
  msg = error_message<data::DataError>([&] { convert_core50(options(root2, out)); });
  EXPECT_NE(msg.find(small.string() + ": frame is 128x128"), std::string::npos) << msg;
  fs::remove_all(root2 / "bbox");
  msg = error_message<data::DataError>([&] { convert_core50(options(root2, out)); });
  EXPECT_NE(msg.find("no CORe50 bbox folder"), std::string::npos) << msg;
}

}  // namespace
}  // namespace auxft::datasets
