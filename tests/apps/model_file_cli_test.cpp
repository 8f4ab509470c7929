// Issue 14 acceptance (one model file everywhere): a tiny model trained by
// `auxft train` (imgsz 64, 1 epoch), exported both ways (`--out m.onnx`
// without --format infers ONNX), and `auxft detect` on the checkpoint, the
// frozen export and the ONNX file (OpenCV DNN) gives the same raw output and
// the same boxes within float tolerance, each at the file's own imgsz (64,
// not 640). Wrong files get one line saying what they are.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "tests/apps/cli_run.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;
using auxft::testing::CliRun;
using auxft::testing::run_cli;

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

struct Run {
  fs::path dir, images, checkpoint, state, exported, onnx;
};

// Two 64x64 images with one box each, a 1-epoch model, its two exports. Once per process.
const Run& run() {
  static const Run r = [] {
    Run w;
    w.dir = auxft::testing::process_temp_dir("auxft_cli_model_file");
    w.images = w.dir / "data" / "images";
    fs::create_directories(w.images);
    fs::create_directories(w.dir / "data" / "labels");
    for (int i = 0; i < 2; ++i) {
      cv::Mat img(64, 64, CV_8UC3, cv::Scalar(90, 100, 110));
      cv::rectangle(img, cv::Point(16, 16), cv::Point(48, 48), cv::Scalar(200 * i, 60, 200 - 150 * i), -1);
      cv::imwrite((w.images / ("im" + std::to_string(i) + ".png")).string(), img);
      std::ofstream(w.dir / "data" / "labels" / ("im" + std::to_string(i) + ".txt")) << i << " 0.5 0.5 0.5 0.5\n";
    }
    const fs::path yaml = w.dir / "data" / "data.yaml";
    std::ofstream(yaml) << "path: " << (w.dir / "data").string() << "\ntrain: images\nval: images\nnames:\n  0: a\n  1: b\n";
    CliRun t = run_cli({"train", "--data", yaml.string(), "--no-distill", "--imgsz", "64", "--epochs", "1", "--batch", "1",
                        "--workers", "1", "--out", (w.dir / "run").string(), "--exist-ok"},
                       w.dir);
    EXPECT_EQ(t.code, 0) << t.output;
    w.checkpoint = w.dir / "run" / "weights" / "last.safetensors";
    w.state = w.dir / "run" / "weights" / "last_state.safetensors";
    w.exported = w.dir / "m.auxft.safetensors";
    w.onnx = w.dir / "m.onnx";
    t = run_cli({"export", "--weights", w.checkpoint.string(), "--out", w.exported.string()}, w.dir);
    EXPECT_EQ(t.code, 0) << t.output;
    t = run_cli({"export", "--weights", w.checkpoint.string(), "--out", w.onnx.string(), "--check"}, w.dir);
    EXPECT_EQ(t.code, 0) << t.output;
    // ONNX inferred from the name; A filled in: 8x8 + 4x4 + 2x2 anchors at 64.
    EXPECT_TRUE(has(t.output, "images [1, 3, 64, 64] -> output0 [1, 6, 84]")) << t.output;
    EXPECT_TRUE(has(t.output, "max |OpenCV DNN - a training checkpoint|")) << t.output;
    return w;
  }();
  return r;
}

// The float32 payload of a .npy file (the header skipped).
std::vector<float> npy_floats(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), {});
  EXPECT_GT(bytes.size(), 10u) << p;
  const size_t header = 10 + static_cast<unsigned char>(bytes[8]) + 256 * static_cast<unsigned char>(bytes[9]);
  std::vector<float> v((bytes.size() - header) / 4);
  std::memcpy(v.data(), bytes.data() + header, v.size() * 4);
  return v;
}

std::vector<std::vector<double>> label_rows(const fs::path& p) {
  std::vector<std::vector<double>> rows;
  std::ifstream in(p);
  for (std::string line; std::getline(in, line);) {
    std::istringstream s(line);
    std::vector<double> row;
    for (double x; s >> x;) row.push_back(x);
    if (!row.empty()) rows.push_back(row);
  }
  return rows;
}

// detect on one model file: the run's output, its raw head output and label rows.
struct Detected {
  std::string output;
  std::vector<float> raw;
  std::vector<std::vector<double>> rows;
};
Detected detect(const fs::path& model, const std::string& tag) {
  const fs::path out = run().dir / ("det_" + tag);
  const CliRun r = run_cli({"detect", "--weights", model.string(), "--source", (run().images / "im0.png").string(), "--out",
                            out.string(), "--exist-ok", "--conf", "0.001", "--max-det", "20", "--save-raw",
                            (run().dir / (tag + ".npy")).string()},
                           run().dir);
  EXPECT_EQ(r.code, 0) << r.output;
  return {r.output, npy_floats(run().dir / (tag + ".npy")), label_rows(out / "labels" / "im0.txt")};
}

// Every row of a has a row of b (not yet taken) with the same class, the box
// within 1e-4 (normalised) and the score within 1e-5: near-equal scores may
// swap places between runtimes, so rows are matched, not compared by rank.
void expect_same_boxes(const Detected& a, const Detected& b, const std::string& what) {
  ASSERT_EQ(a.rows.size(), b.rows.size()) << what;
  std::vector<bool> taken(b.rows.size(), false);
  for (const auto& row : a.rows) {
    bool found = false;
    for (size_t j = 0; j < b.rows.size() && !found; ++j) {
      bool same = !taken[j] && b.rows[j].size() == row.size() && b.rows[j][0] == row[0];
      for (size_t k = 1; same && k < row.size(); ++k) same = std::fabs(b.rows[j][k] - row[k]) <= (k == 5 ? 1e-5 : 1e-4);
      if (same) taken[j] = found = true;
    }
    EXPECT_TRUE(found) << what << ": no match for class " << row[0] << " score " << row.back();
  }
}

TEST(ModelFileCli, DetectGivesTheSameBoxesFromCheckpointExportAndOnnx) {
  const Detected ckpt = detect(run().checkpoint, "ckpt"), frozen = detect(run().exported, "frozen"),
                 onnx = detect(run().onnx, "onnx");
  for (const Detected* d : {&ckpt, &frozen, &onnx}) {
    EXPECT_TRUE(has(d->output, "64x64")) << d->output;  // the file's imgsz, not 640
    EXPECT_EQ(d->raw.size(), 6u * 84u);                 // [1, 4 + nc, A] at 64
    EXPECT_FALSE(d->rows.empty()) << d->output;
  }
  EXPECT_TRUE(has(onnx.output, "m.onnx: yolov8n nc=2")) << onnx.output;
  for (const Detected* d : {&frozen, &onnx}) {
    double m = 0, mag = 0;
    for (size_t i = 0; i < ckpt.raw.size(); ++i) {
      m = std::max(m, std::fabs(static_cast<double>(d->raw[i]) - ckpt.raw[i]));
      mag = std::max(mag, std::fabs(static_cast<double>(ckpt.raw[i])));
    }
    EXPECT_LE(m, 1e-4 * std::max(1.0, mag)) << (d == &onnx ? "onnx" : "frozen");
  }
  expect_same_boxes(ckpt, frozen, "frozen");
  expect_same_boxes(ckpt, onnx, "onnx");
}

TEST(ModelFileCli, AnExplicitImgszOverridesWithANoteOrIsRefusedByOnnx) {
  CliRun r = run_cli({"detect", "--weights", run().checkpoint.string(), "--source", run().images.string(), "--out",
                      (run().dir / "det96").string(), "--exist-ok", "--imgsz", "96"},
                     run().dir);
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(has(r.output, "note: --imgsz 96 overrides the model's 64")) << r.output;
  EXPECT_TRUE(has(r.output, "96x96")) << r.output;
  r = run_cli({"detect", "--weights", run().onnx.string(), "--source", run().images.string(), "--out",
               (run().dir / "det96o").string(), "--imgsz", "96"},
              run().dir);
  EXPECT_NE(r.code, 0) << r.output;
  EXPECT_TRUE(has(r.output, "is an ONNX model of fixed input 64x64 (export it again with --imgsz 96)")) << r.output;
}

// The error is the last line of the output, and the only one after "error:".
void expect_one_line_error(const std::vector<std::string>& args, const std::string& text) {
  const CliRun r = run_cli(args, run().dir);
  EXPECT_NE(r.code, 0) << r.output;
  const size_t at = r.output.find("auxft: error: ");
  ASSERT_NE(at, std::string::npos) << "exit " << r.code << ": " << r.output;
  const std::string error = r.output.substr(at);
  EXPECT_TRUE(has(error, text)) << r.output;
  EXPECT_LE(std::count(error.begin(), error.end(), '\n'), 1) << r.output;
}

TEST(ModelFileCli, WrongFilesGetOneLineSayingWhatTheyAre) {
  const std::string src = (run().images / "im0.png").string(), out = (run().dir / "wrong").string();
  expect_one_line_error({"detect", "--weights", run().state.string(), "--source", src, "--out", out},
                        "is a training state (resume reads it), not a model file");
  expect_one_line_error({"detect", "--weights", src, "--source", src, "--out", out},
                        "im0.png: not a model file (neither safetensors nor ONNX)");
  expect_one_line_error({"export", "--weights", run().onnx.string(), "--out", (run().dir / "x.safetensors").string()},
                        "m.onnx: an ONNX model, but --weights expects a training checkpoint or an `auxft export` .safetensors file");
  expect_one_line_error({"export", "--weights", run().checkpoint.string(), "--out", (run().dir / "y.onnx").string(),
                         "--format", "safetensors"},
                        "--out " + (run().dir / "y.onnx").string() + " ends in .onnx but --format is safetensors");
  EXPECT_FALSE(fs::exists(run().dir / "y.onnx"));
}

}  // namespace
