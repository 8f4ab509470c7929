// Issue 15 item 5: every writer of the CLI on a small tmpfs that fills
// mid-write, and on a read-only one. Each test runs the real command twice:
// once with room (the "previous good" outputs, copied), then on a disk with no
// room (tests/support/small_fs.h) and asserts: a clean nonzero exit (no
// signal), one line "<errno text> writing <path>" naming a file of that
// output, every earlier file byte for byte as it was, nothing new under a
// final name and no temp file "*.tmp.<pid>" left. Without mount rights the
// tests skip (GTEST_SKIP, with the reason).
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <string>
#include <vector>

#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"
#include "tests/apps/disk_full_support.h"
#include "tests/support/reference.h"
#include "tests/support/small_fs.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;
using namespace auxft::testing::disk;  // inputs(), snapshot(), expect_refused(), SmallFs, run_cli, ...

TEST(DiskFull, ExportSafetensorsAndOnnx) {
  const uintmax_t w = fs::file_size(inputs().weights);
  SmallFs small("auxft_disk_export", static_cast<int64_t>(3 * w / 1024 + 1024));
  AUXFT_REQUIRE_SMALL_FS(small);
  for (const char* name : {"m.auxft.safetensors", "m.onnx"}) {
    SCOPED_TRACE(name);
    ASSERT_TRUE(small.set_read_only(false));
    const fs::path out = small.dir() / name;
    check_writer(small, {"export", "--weights", inputs().weights.string(), "--out", out.string(), "--force"}, out);
  }
}

TEST(DiskFull, DetectLabelsImagesCropsAndRawOutput) {
  SmallFs small("auxft_disk_detect", 4096);
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path out = small.dir() / "det";
  // conf 0.01: the random model's boxes, so there are labels and crops to write.
  check_writer(small,
               {"detect", "--weights", inputs().weights.string(), "--source", inputs().image.string(), "--imgsz",
                "64", "--conf", "0.01", "--out", out.string(), "--exist-ok", "--save-crop",
                "--save-raw", (out / "raw.npy").string(), "--threads", "1"},
               out);
}

TEST(DiskFull, ValMetricsAndPlots) {
  SmallFs small("auxft_disk_val", 8192);
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path out = small.dir() / "val";
  check_writer(small,
               {"val", "--model", inputs().weights.string(), "--data", inputs().yaml.string(), "--imgsz", "64",
                "--out", out.string(), "--exist-ok", "--workers", "1", "--threads", "1"},
               out);
}

// The store's sidecar lock <store>.lock is its first write: on a read-only
// disk its open fails and is worded like every failed write (it once read
// "cannot open the store lock P: Read-only file system").
TEST(DiskFull, PersonalizeEnrollKeepsTheStore) {
  SmallFs small("auxft_disk_enroll", 1024);
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path store = small.dir() / "store.json";
  check_writer(small,
               {"personalize", "enroll", "--model", inputs().weights.string(), "--store", store.string(), "--image",
                inputs().image.string(), "--features", "last", "--box", "16,16,48,48", "--name", "mug",
                "--threads", "1"},
               store);
}

TEST(DiskFull, ConvertOutput) {
  const fs::path pt = fs::path(auxft::testing::reference_dir("tests/nn/ref/torch_pickle_ref.py", "yolo")) / "ckpt.pt";
  SmallFs small("auxft_disk_convert", static_cast<int64_t>(3 * fs::file_size(pt) / 1024 + 1024));
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path out = small.dir() / "ckpt.safetensors";
  check_writer(small, {"convert", pt.string(), "-o", out.string()}, out);
}

// The oracle cache's shards and manifest on a full disk (issue 15 item 5).
TEST(DiskFull, CacheOracleShardsAndManifest) {
  SmallFs small("auxft_disk_cache", 2048);
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path out = small.dir() / "cache";
  const std::vector<std::string> args{"cache-oracle", "--data",     inputs().yaml.string(), "--oracle", "builtin",
                                      "--imgsz",      "56",         "--out",                out.string(), "--shard-size",
                                      "1",            "--threads",  "1"};
  // A full disk before the first shard: refused, nothing cached, nothing
  // recorded as failed; only the writer's empty lock file (docs/oracle_cache.md:
  // it stays, as removing it would race with the next writer).
  ASSERT_TRUE(small.fill_leaving(0));
  ASSERT_TRUE(snapshot(small.dir()).empty());
  expect_refused(run_cli(args, inputs().dir), kFull, out, small.dir(), {{"cache/.lock", ""}});
  // With room again the same command builds the whole cache.
  small.remove_filler();
  expect_ok(run_cli(args, inputs().dir));
  EXPECT_TRUE(fs::exists(out / "manifest.json"));
  const Snapshot good = snapshot(small.dir());
  ASSERT_TRUE(small.set_read_only(true));
  // A complete cache needs no write: a rerun on a read-only disk verifies it and succeeds.
  expect_ok(run_cli(args, inputs().dir));
  EXPECT_EQ(snapshot(small.dir()), good);
}

TEST(DiskFull, DataSynthStopsNamingTheFile) {
  SmallFs small("auxft_disk_synth", 2048);  // the small scale writes ~29 MB
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path out = small.dir() / "synth";
  const CliRun r = run_cli({"data", "synth", "--out", out.string(), "--quiet", "--threads", "1"}, inputs().dir);
  EXPECT_FALSE(r.signalled) << r.output;
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(kFull + out.string()), std::string::npos) << r.output;
  EXPECT_TRUE(temp_files_under(small.dir()).empty()) << temp_files_under(small.dir()).front();
}

// The annotated video of `detect` (export/predict_source.cpp): VideoWriter
// reports no write error, so the video is written to <stem>.tmp.<pid>.mp4,
// read back and renamed. On a disk with room for half of it: refused naming
// the .mp4, the earlier video byte for byte, and into a fresh folder no file
// under the final name; no temp file either way.
TEST(DiskFull, DetectVideoLeavesNoTornMp4) {
  const fs::path video = inputs().dir / "clip.mp4";
  {
    cv::VideoWriter w(video.string(), cv::VideoWriter::fourcc('m', 'p', '4', 'v'), 10, cv::Size(160, 128));
    if (!w.isOpened()) GTEST_SKIP() << "this OpenCV cannot write an mp4v video";
    cv::Mat frame(128, 160, CV_8UC3);
    for (int i = 0; i < 24; ++i) {
      cv::randu(frame, 0, 255);  // noise: a video of some size
      w.write(frame);
    }
  }
  SmallFs small("auxft_disk_video", 8192);
  AUXFT_REQUIRE_SMALL_FS(small);
  auto args = [&](const fs::path& out) {
    return std::vector<std::string>{"detect", "--weights", inputs().weights.string(), "--source", video.string(),
                                    "--imgsz", "64", "--out", out.string(), "--exist-ok", "--threads", "1"};
  };
  const fs::path out = small.dir() / "det", mp4 = out / "clip.mp4";
  expect_ok(run_cli(args(out), inputs().dir));
  cv::VideoCapture cap(mp4.string());
  ASSERT_TRUE(cap.isOpened());
  EXPECT_EQ(cap.get(cv::CAP_PROP_FRAME_COUNT), 24);
  cap.release();
  const int64_t half_kib = static_cast<int64_t>(fs::file_size(mp4) / 2048);
  ASSERT_GT(half_kib, 16) << "the annotated video is too small to fill a disk halfway";
  const Snapshot good = snapshot(small.dir());
  ASSERT_TRUE(small.fill_leaving(half_kib));
  expect_refused(run_cli(args(out), inputs().dir), kFull, mp4, small.dir(), good);
  // Into a fresh folder: its per-frame labels are whole files; the video is not there at all.
  const fs::path fresh = small.dir() / "det2";
  const CliRun r = run_cli(args(fresh), inputs().dir);
  EXPECT_FALSE(r.signalled) << r.output;
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(kFull + (fresh / "clip.mp4").string()), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(fresh / "clip.mp4"));
  EXPECT_TRUE(temp_files_under(small.dir()).empty()) << temp_files_under(small.dir()).front();
  EXPECT_EQ(r.output.find(kFull), r.output.rfind(kFull)) << "said more than once:\n" << r.output;
  small.remove_filler();
  fs::remove_all(fresh);
  ASSERT_TRUE(small.set_read_only(true));
  expect_refused(run_cli(args(out), inputs().dir), kReadOnly, out, small.dir(), good);
}

// `auxft data openimages` (datasets/openimages.cpp) on a disk that fills in
// the middle of the import: refused naming a file of the output, every file
// already there whole (as the import with room wrote it), no temp file; with
// room again the same command finishes it as the import with room. A rerun of
// a complete import writes nothing, so it succeeds on a read-only disk; a new
// import there is refused naming its folder.
TEST(DiskFull, DataOpenImagesStopsWholeAndResumes) {
  const fs::path src = inputs().dir / "oi", remap = inputs().dir / "oi_remap.csv";
  fs::create_directories(src / "validation");
  std::ofstream(src / "oidv6-class-descriptions.csv") << "LabelName,DisplayName\n/m/mug,Mug\n";
  std::ofstream(remap) << "openimages_display_name,target_class,target_id\nMug,mug,0\n";
  std::ofstream csv(src / "validation-annotations-bbox.csv");
  csv << "ImageID,Source,LabelName,Confidence,XMin,XMax,YMin,YMax,IsOccluded,IsTruncated,IsGroupOf,IsDepiction,IsInside\n";
  cv::Mat img(96, 128, CV_8UC3);
  for (int i = 0; i < 40; ++i) {
    const std::string id = "bbbb0000000000" + std::to_string(10 + i);
    csv << id << ",xclick,/m/mug,1,0.1,0.6,0.2,0.7,0,0,0,0,0\n";
    cv::randu(img, 0, 255);  // noise: ~20 KB a JPEG
    ASSERT_TRUE(cv::imwrite((src / "validation" / (id + ".jpg")).string(), img));
  }
  csv.close();
  SmallFs small("auxft_disk_openimages", 4096);
  AUXFT_REQUIRE_SMALL_FS(small);
  auto args = [&](const fs::path& out) {
    return std::vector<std::string>{"data", "openimages", "--src", src.string(), "--out", out.string(),
                                    "--remap", remap.string(), "--mode", "copy", "--quiet"};
  };
  const fs::path good_out = small.dir() / "good", out = small.dir() / "cut";
  expect_ok(run_cli(args(good_out), inputs().dir));
  const Snapshot good = snapshot(good_out);
  ASSERT_EQ(good.size(), 82u);  // 40 images, 40 labels, data.yaml, the manifest
  ASSERT_TRUE(small.fill_leaving(static_cast<int64_t>(fs::file_size(good_out / "val/images/bbbb000000000030.jpg") / 1024 * 15)));
  const CliRun r = run_cli(args(out), inputs().dir);
  EXPECT_FALSE(r.signalled) << r.output;
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(kFull + out.string() + "/"), std::string::npos) << r.output;
  EXPECT_TRUE(temp_files_under(small.dir()).empty()) << temp_files_under(small.dir()).front();
  const Snapshot cut = snapshot(out);
  EXPECT_LT(cut.size(), good.size());
  EXPECT_GT(cut.count("val/images/bbbb000000000010.jpg"), 0u) << "the disk filled before the first image";
  for (const auto& [name, bytes] : cut)
    if (name != ".auxft-openimages.json") EXPECT_TRUE(good.count(name) && good.at(name) == bytes) << name << " is torn";
  small.remove_filler();
  expect_ok(run_cli(args(out), inputs().dir));
  Snapshot resumed = snapshot(out), want = good;
  resumed.erase("data.yaml");  // names its own folder
  want.erase("data.yaml");
  EXPECT_EQ(resumed, want);
  ASSERT_TRUE(small.set_read_only(true));
  expect_ok(run_cli(args(good_out), inputs().dir));
  EXPECT_EQ(snapshot(good_out), good);
  expect_refused(run_cli(args(small.dir() / "new"), inputs().dir), kReadOnly, small.dir() / "new", small.dir(),
                 snapshot(small.dir()));
}

}  // namespace
