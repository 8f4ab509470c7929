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
#include <string>
#include <vector>

#include "nn/checkpoint.h"
#include "nn/safetensors.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"
#include "tests/apps/cli_run.h"
#include "tests/support/reference.h"
#include "tests/support/small_fs.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;
using auxft::testing::CliRun;
using auxft::testing::read_bytes;
using auxft::testing::run_cli;
using auxft::testing::SmallFs;
using auxft::testing::temp_files_under;
using Snapshot = std::map<std::string, std::string>;  // relative path -> bytes

constexpr const char* kFull = "no space left on device writing ";
constexpr const char* kReadOnly = "read-only file system writing ";

// Inputs shared by the tests (outside the small filesystems): a tiny random
// YOLOv8n with 2 classes, two 64x64 images with one box each, their data.yaml.
struct Inputs {
  fs::path dir, weights, image, yaml;
};

const Inputs& inputs() {
  static const Inputs in = [] {
    Inputs w;
    w.dir = auxft::testing::process_temp_dir("auxft_disk_full");
    w.weights = w.dir / "tiny.safetensors";
    auxft::nn::YoloV8 m({'n', 2, 0, true});
    auxft::nn::save_weights(m, w.weights.string(), auxft::nn::yolov8_metadata(m));
    fs::create_directories(w.dir / "data" / "images");
    fs::create_directories(w.dir / "data" / "labels");
    for (int i = 0; i < 2; ++i) {
      cv::Mat img(64, 64, CV_8UC3, cv::Scalar(90, 100, 110));
      cv::rectangle(img, cv::Point(16, 16), cv::Point(48, 48), cv::Scalar(200 * i, 60, 200 - 150 * i), -1);
      cv::imwrite((w.dir / "data" / "images" / ("im" + std::to_string(i) + ".png")).string(), img);
      std::ofstream(w.dir / "data" / "labels" / ("im" + std::to_string(i) + ".txt")) << i << " 0.5 0.5 0.5 0.5\n";
    }
    w.image = w.dir / "data" / "images" / "im0.png";
    w.yaml = w.dir / "data" / "data.yaml";
    std::ofstream(w.yaml) << "path: " << (w.dir / "data").string() << "\ntrain: images\nval: images\nnames:\n  0: a\n  1: b\n";
    return w;
  }();
  return in;
}

Snapshot snapshot(const fs::path& root) {
  Snapshot s;
  for (const auto& e : fs::recursive_directory_iterator(root))
    if (e.is_regular_file() && e.path().filename() != "filler")
      s[fs::relative(e.path(), root).string()] = read_bytes(e.path());
  return s;
}

// The run failed cleanly, saying `why` about a file under `under`, and left
// `root` exactly as `before` with no temp file.
void expect_refused(const CliRun& r, const std::string& why, const fs::path& under, const fs::path& root,
                    const Snapshot& before) {
  EXPECT_FALSE(r.signalled) << "killed by signal " << r.signal << "\n" << r.output;
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(why + under.string()), std::string::npos) << "expected \"" << why << under.string()
                                                                     << "...\" in:\n" << r.output;
  EXPECT_EQ(r.output.find("bad_alloc"), std::string::npos) << r.output;
  EXPECT_TRUE(temp_files_under(root).empty()) << temp_files_under(root).front();
  const Snapshot after = snapshot(root);
  EXPECT_EQ(after.size(), before.size());
  for (const auto& [name, bytes] : before) {
    auto it = after.find(name);
    ASSERT_NE(it, after.end()) << name << " is gone";
    EXPECT_TRUE(it->second == bytes) << name << " changed";
  }
}

void expect_ok(const CliRun& r) {
  ASSERT_FALSE(r.signalled) << r.output;
  ASSERT_EQ(r.code, 0) << r.output;
}

// Runs `args` with room, then on a full and on a read-only `small`: both refused, outputs kept.
void check_writer(SmallFs& small, const std::vector<std::string>& args, const fs::path& out) {
  const fs::path& cwd = inputs().dir;
  expect_ok(run_cli(args, cwd));
  const Snapshot good = snapshot(small.dir());
  ASSERT_FALSE(good.empty());
  ASSERT_TRUE(small.fill_leaving(0));
  expect_refused(run_cli(args, cwd), kFull, out, small.dir(), good);
  small.remove_filler();
  ASSERT_TRUE(small.set_read_only(true));
  expect_refused(run_cli(args, cwd), kReadOnly, out, small.dir(), good);
}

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

// A 2-epoch training on a disk with room for one epoch's checkpoints but not
// for the second's temp file: the run stops naming it, epoch 1's files load,
// and after the disk grows `--resume` finishes the run.
TEST(DiskFull, TrainStopsKeepsTheLastEpochAndResumes) {
  const int64_t w = static_cast<int64_t>(fs::file_size(inputs().weights));
  // Epoch 1: last_state (~4 w: model, 2 Adam slots, EMA) + last + best (w each) + ~1 MB of plots.
  SmallFs small("auxft_disk_train", (15 * w / 2) / 1024);
  AUXFT_REQUIRE_SMALL_FS(small);
  const fs::path run = small.dir() / "run";
  const std::vector<std::string> args{"train", "--data", inputs().yaml.string(), "--no-distill", "--imgsz", "64",
                                      "--epochs", "2", "--batch", "1", "--workers", "1", "--out", run.string(),
                                      "--exist-ok"};
  const CliRun r = run_cli(args, inputs().dir);
  EXPECT_FALSE(r.signalled) << r.output;
  ASSERT_NE(r.code, 0) << r.output;
  EXPECT_NE(r.output.find(kFull + (run / "weights").string()), std::string::npos) << r.output;
  EXPECT_TRUE(temp_files_under(small.dir()).empty()) << temp_files_under(small.dir()).front();
  const auto state = auxft::nn::TrainingState::load((run / "weights" / "last_state.safetensors").string());
  EXPECT_EQ(state.meta.epoch, auxft::nn::Checkpoint::load((run / "weights" / "last.safetensors").string()).meta.epoch);
  const std::string csv = read_bytes(run / "results.csv");
  EXPECT_LE(std::count(csv.begin(), csv.end(), '\n'), 3) << csv;  // header + at most the 2 epochs

  ASSERT_TRUE(small.resize(16 * w / 1024));
  const CliRun resumed = run_cli({"train", "--resume", run.string(), "--workers", "1"}, inputs().dir);
  expect_ok(resumed);
  const std::string csv2 = read_bytes(run / "results.csv");
  EXPECT_EQ(std::count(csv2.begin(), csv2.end(), '\n'), 3) << csv2;
}

// The run folder on a read-only disk: refused naming the folder, nothing
// written (the trainer's create_directories once said "filesystem error:
// cannot create directories: Read-only file system [P]").
TEST(DiskFull, TrainIntoAReadOnlyFolder) {
  SmallFs small("auxft_disk_train_ro", 256);
  AUXFT_REQUIRE_SMALL_FS(small);
  ASSERT_TRUE(small.set_read_only(true));
  const fs::path run = small.dir() / "run";
  const CliRun r = run_cli({"train", "--data", inputs().yaml.string(), "--no-distill", "--imgsz", "64", "--epochs",
                            "1", "--batch", "1", "--workers", "1", "--out", run.string()},
                           inputs().dir);
  expect_refused(r, kReadOnly, run, small.dir(), {});
}

}  // namespace
