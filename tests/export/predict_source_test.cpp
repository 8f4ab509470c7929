// --source expansion (image, folder, glob, list file, video), video frames,
// annotated videos and crops (export/predict_source.h).
#include "export/predict_source.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include "tests/support/error_message.h"
#include "tests/support/temp_dirs.h"

namespace auxft::exporting {
namespace {

namespace fs = std::filesystem;

fs::path fresh(const std::string& name) {
  const fs::path d = auxft::testing::process_temp_dir("predict_source") / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void image(const fs::path& p, int w = 32, int h = 24) {
  ASSERT_TRUE(cv::imwrite(p.string(), cv::Mat(h, w, CV_8UC3, cv::Scalar(10, 20, 30))));
}

// A 5-frame 64x48 mp4v video; false when this OpenCV cannot write one.
bool video(const fs::path& p, int frames = 5) {
  cv::VideoWriter w(p.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), 10, cv::Size(64, 48));
  if (!w.isOpened()) return false;
  for (int i = 0; i < frames; ++i) w.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar(20 * i, 90, 160)));
  return true;
}

std::vector<std::string> names(const std::vector<fs::path>& files) {
  std::vector<std::string> out;
  for (const auto& f : files) out.push_back(f.filename().string());
  return out;
}

TEST(PredictSource, FolderGlobAndListFile) {
  const fs::path d = fresh("kinds");
  image(d / "b.jpg");
  image(d / "a.png");
  std::ofstream(d / "notes.md") << "not an image";
  ASSERT_TRUE(video(d / "c.mp4"));
  EXPECT_EQ(names(list_sources(d.string())), (std::vector<std::string>{"a.png", "b.jpg", "c.mp4"}));
  EXPECT_EQ(names(list_sources((d / "*.jpg").string())), (std::vector<std::string>{"b.jpg"}));
  EXPECT_EQ(names(list_sources((d / "[ab].*").string())), (std::vector<std::string>{"a.png", "b.jpg"}));
  fs::create_directories(d / "sub");
  image(d / "sub" / "z.jpg");
  // Relative to the list's folder; comments and blank lines skipped; a folder and a glob as entries.
  std::ofstream(d / "list.txt") << "# my images\nb.jpg\n\n  c.mp4  \nsub\n" << (d / "a.*").string() << "\n";
  EXPECT_EQ(names(list_sources((d / "list.txt").string())),
            (std::vector<std::string>{"b.jpg", "c.mp4", "z.jpg", "a.png"}));
  EXPECT_EQ(names(list_sources((d / "b.jpg").string())), (std::vector<std::string>{"b.jpg"}));
}

TEST(PredictSource, ErrorsNameTheSource) {
  const fs::path d = fresh("errors");
  image(d / "a.jpg");
  std::ofstream(d / "list.txt") << "a.jpg\nmissing.jpg\n";
  const std::string list = (d / "list.txt").string();
  EXPECT_EQ(auxft::testing::error_message([&] { list_sources(list); }),
            "source " + list + ":2: '" + (d / "missing.jpg").string() + "': no such file or directory");
  const std::string glob = (d / "*.png").string();
  EXPECT_EQ(auxft::testing::error_message([&] { list_sources(glob); }),
            "source: the glob '" + glob + "' matches no image or video");
  EXPECT_EQ(auxft::testing::error_message([&] { list_sources((d / "nope").string()); }),
            "source: '" + (d / "nope").string() + "': no such file or directory");
  fs::create_directories(d / "empty");
  EXPECT_EQ(auxft::testing::error_message([&] { list_sources((d / "empty").string()); }),
            "source " + (d / "empty").string() + ": no images or videos found");
}

TEST(PredictSource, VideoFramesAndAnnotatedVideo) {
  const fs::path d = fresh("video");
  if (!video(d / "v.mp4")) GTEST_SKIP() << "this OpenCV cannot write mp4v video";
  image(d / "a.jpg");
  std::ofstream(d / "bad.avi") << "not a video";
  std::vector<std::string> seen, described, skipped;
  AnnotatedOutput out(d / "out");
  for_each_frame(
      {d / "a.jpg", d / "v.mp4", d / "bad.avi"},
      [&](const SourceFrame& f, size_t i) {
        seen.push_back(f.stem() + "@" + std::to_string(i));
        described.push_back(f.describe(i, 3));
        EXPECT_EQ(f.image.cols, f.is_video() ? 64 : 32);
        out.write(f, f.image);
      },
      [&](const fs::path& p, const std::string& why) { skipped.push_back(p.filename().string() + ": " + why); });
  out.close();
  ASSERT_EQ(seen.size(), 6u);
  EXPECT_EQ(seen, (std::vector<std::string>{"a@0", "v_1@1", "v_2@1", "v_3@1", "v_4@1", "v_5@1"}));
  EXPECT_EQ(described[0], "image 1/3 " + (d / "a.jpg").string());
  EXPECT_EQ(described[5], "video 2/3 (frame 5/5) " + (d / "v.mp4").string());
  ASSERT_EQ(skipped.size(), 1u);
  EXPECT_EQ(skipped[0].rfind("bad.avi: cannot open the video", 0), 0u) << skipped[0];
  EXPECT_TRUE(fs::exists(d / "out" / "a.jpg"));
  cv::VideoCapture cap((d / "out" / "v.mp4").string());
  ASSERT_TRUE(cap.isOpened());
  int frames = 0;
  for (cv::Mat f; cap.read(f); ++frames) EXPECT_EQ(f.size(), cv::Size(64, 48));
  EXPECT_EQ(frames, 5);
}

TEST(PredictSource, CropsAsUltralyticsSaveOneBox) {
  cv::Mat img(100, 100, CV_8UC3);
  for (int y = 0; y < 100; ++y)
    for (int x = 0; x < 100; ++x) img.at<cv::Vec3b>(y, x) = cv::Vec3b(x, y, 0);
  // (10, 10, 30, 20): centre (20, 15), size 20x10 -> 30.4 x 20.2 -> x [4.8, 35.2) y [4.9, 25.1) truncated.
  const cv::Mat c = crop_box(img, {10, 10, 30, 20, 0.9f, 0});
  ASSERT_EQ(c.size(), cv::Size(31, 21));
  EXPECT_EQ(c.at<cv::Vec3b>(0, 0), cv::Vec3b(4, 4, 0));
  // Clipped at the border.
  // Clipped at the border: x [84.9, 105.1) -> [84, 100), y [-5.1, 15.1) -> [0, 15).
  EXPECT_EQ(crop_box(img, {90, 0, 100, 10, 0.9f, 0}).size(), cv::Size(16, 15));
  const fs::path d = fresh("crops");
  EXPECT_EQ(save_crop(d, "my/mug", "a", img, {10, 10, 30, 20, 0.9f, 0}), d / "crops" / "my_mug" / "a.jpg");
  EXPECT_EQ(save_crop(d, "my/mug", "a", img, {10, 10, 30, 20, 0.9f, 0}), d / "crops" / "my_mug" / "a2.jpg");
  EXPECT_EQ(cv::imread((d / "crops" / "my_mug" / "a2.jpg").string()).size(), cv::Size(31, 21));
  // Issue 15: a hostile class name cannot leave crops/ or hide its folder.
  EXPECT_EQ(save_crop(d, "..", "a", img, {10, 10, 30, 20, 0.9f, 0}), d / "crops" / "_.." / "a.jpg");
  EXPECT_EQ(save_crop(d, "x\x1b[2J", "a", img, {10, 10, 30, 20, 0.9f, 0}), d / "crops" / "x_[2J" / "a.jpg");
}

// Issue 15: a video whose frames exceed the image pixel limit is skipped
// before a frame is decoded, naming its size and the limit.
TEST(PredictSource, VideoOverThePixelLimitIsSkippedBeforeDecoding) {
  const fs::path d = fresh("video_limit");
  if (!video(d / "v.mp4")) GTEST_SKIP() << "this OpenCV cannot write mp4v video";
  auto run = [&] {
    std::vector<std::string> skipped;
    int frames = 0;
    for_each_frame(
        {d / "v.mp4"}, [&](const SourceFrame&, size_t) { ++frames; },
        [&](const fs::path& p, const std::string& why) { skipped.push_back(p.filename().string() + ": " + why); });
    return std::make_pair(frames, skipped);
  };
  ::setenv("AUXFT_MAX_IMAGE_PIXELS", "3071", 1);  // one pixel under 64x48
  const auto [frames, skipped] = run();
  ::setenv("AUXFT_MAX_IMAGE_PIXELS", "3072", 1);
  const auto [frames_at_limit, skipped_at_limit] = run();
  ::unsetenv("AUXFT_MAX_IMAGE_PIXELS");
  EXPECT_EQ(frames, 0);
  EXPECT_EQ(skipped, (std::vector<std::string>{"v.mp4: the video header claims 64x48 (3072 pixels), which exceeds the "
                                               "limit of 3071 pixels (AUXFT_MAX_IMAGE_PIXELS)"}));
  EXPECT_EQ(frames_at_limit, 5);
  EXPECT_TRUE(skipped_at_limit.empty());
}

}  // namespace
}  // namespace auxft::exporting
