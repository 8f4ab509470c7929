// Parity of our YOLOv8 with an independent PyTorch implementation
// (tests/nn/ref/yolov8_ref.py, written from the spec): seeded random weights
// and random BN running statistics, saved as safetensors with ultralytics
// names, are loaded strictly into our model; then for n and s, 80 and 31
// classes, 640 and 672 input (batch 1):
//   - eval mode: the decoded [1, 4 + nc, A] output (box rows and score rows);
//   - train mode: the three raw maps, and the BN running statistics after
//     the step (momentum 0.03, unbiased variance);
//   - for one case per (scale, nc), covering both sizes: one backward of the
//     fixed scalar loss L = sum_l <map_l, R_l> (seeded R_l), every parameter
//     gradient. The script picks these inputs away from max-pool near-ties
//     in SPPF (gap >= 1e-5), where the gradient is discontinuous and float32
//     rounding alone decides which element gets it (torch f32 and f64 differ
//     by 0.5% there).
// Forward error: max|ours - ref| / max|ref| per tensor <= 1e-4; gradients:
// the same relative error < 1e-3 on every tensor.
//
// The Python script runs once per script version: its outputs are cached in
// TempDir/auxft_yolov8_parity_<hash>, made under a file lock in a private
// directory and renamed into place, so the 8 ctest processes (even in
// parallel) share one run.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/file.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <mutex>
#include <sstream>

#include "core/autograd/grad_mode.h"
#include "core/autograd/tape.h"
#include "core/npy.h"
#include "nn/safetensors.h"
#include "nn/yolo/yolov8.h"

namespace auxft::nn {
namespace {
namespace fs = std::filesystem;

const char* kScript = AUXFT_SOURCE_DIR "/tests/nn/ref/yolov8_ref.py";

// Runs the reference script once (per script content) and returns its output dir.
std::string reference_dir() {
  static std::string dir;
  static std::string error;
  static std::once_flag once;
  std::call_once(once, [] {
    std::ifstream in(kScript, std::ios::binary);
    const std::string text{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
    if (text.empty()) {
      error = std::string("cannot read ") + kScript;
      return;
    }
    std::ostringstream name;
    name << "auxft_yolov8_parity_" << std::hex << std::hash<std::string>{}(text);
    const fs::path final_dir = fs::path(::testing::TempDir()) / name.str();
    // One generator at a time: concurrent ctest processes wait here for the
    // first one (two torch runs at once on 2 cores take 50x longer).
    const std::string lock_path = final_dir.string() + ".lock";
    const int lock_fd = ::open(lock_path.c_str(), O_CREAT | O_RDWR, 0644);
    if (lock_fd >= 0) ::flock(lock_fd, LOCK_EX);
    struct Unlock {
      int fd;
      ~Unlock() {
        if (fd >= 0) ::close(fd);  // releases the flock
      }
    } unlock{lock_fd};
    if (fs::exists(final_dir / "DONE")) {
      dir = final_dir.string();
      return;
    }
    const fs::path work = final_dir.string() + ".tmp" + std::to_string(::getpid());
    fs::remove_all(work);
    const std::string cmd = std::string(AUXFT_PYTHON) + " " + kScript + " parity " + work.string();
    const auto t0 = std::chrono::steady_clock::now();
    const int rc = std::system(cmd.c_str());
    std::printf("reference script: %.1f s\n",
                std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    if (rc != 0 || !fs::exists(work / "DONE")) {
      error = "reference script failed (rc " + std::to_string(rc) + "): " + cmd +
              "  (needs Debian's python3-torch and python3-numpy; scripts/setup.sh installs them)";
      return;
    }
    std::error_code ec;
    fs::rename(work, final_dir, ec);  // fails when a concurrent run got there first: use theirs
    if (ec) fs::remove_all(work);
    dir = final_dir.string();
  });
  if (!error.empty()) ADD_FAILURE() << error;
  return dir;
}

struct RelErr {
  double err = 0, ref_max = 0;
  double rel() const { return err / std::max(ref_max, 1e-30); }
};
RelErr rel_err(const Tensor& ours, const Tensor& ref, int64_t row_lo = 0, int64_t row_hi = -1) {
  // For [1, R, A] tensors, rows [row_lo, row_hi) only; else the whole tensor.
  const std::vector<double> a = ours.to_vector(), b = ref.to_vector();
  size_t lo = 0, hi = b.size();
  if (row_hi >= 0) {
    const auto A = static_cast<size_t>(ref.size(-1));
    lo = static_cast<size_t>(row_lo) * A;
    hi = static_cast<size_t>(row_hi) * A;
  }
  RelErr r;
  for (size_t i = lo; i < hi; ++i) {
    r.err = std::max(r.err, std::abs(a[i] - b[i]));
    r.ref_max = std::max(r.ref_max, std::abs(b[i]));
  }
  return r;
}

void run_case(char scale, int64_t nc, int64_t imgsz, bool with_backward) {
  const std::string root = reference_dir();
  if (root.empty()) return;
  const std::string tag = std::string(1, scale) + std::to_string(nc);
  const std::string dir = root + "/" + tag + "_" + std::to_string(imgsz);
  const std::string weights = root + "/weights_" + tag + ".safetensors";
  // Must agree with BACKWARD in the script (a missing file fails below).
  if (with_backward) {
    ASSERT_TRUE(fs::exists(dir + "/grads.safetensors")) << dir;
  }

  YoloV8 model({scale, nc, 0, /*init=*/false});
  load_weights(model, weights);  // strict: every name and shape must match
  const Tensor x = load_npy(dir + "/x.npy");
  ASSERT_EQ(x.shape(), (Shape{1, 3, imgsz, imgsz}));

  // ---- eval: decoded output ------------------------------------------------
  auto t0 = std::chrono::steady_clock::now();
  {
    NoGradGuard ng;
    model.eval();
    const Tensor y = model.forward(x).y;
    const Tensor yr = load_npy(dir + "/y.npy");
    ASSERT_EQ(y.shape(), yr.shape());
    const RelErr box = rel_err(y, yr, 0, 4), cls = rel_err(y, yr, 4, 4 + nc);
    std::printf("%s_%lld eval y: boxes max err %.3g (rel %.3g of %.4g), scores max err %.3g (rel %.3g of %.4g)\n",
                tag.c_str(), static_cast<long long>(imgsz), box.err, box.rel(), box.ref_max, cls.err, cls.rel(),
                cls.ref_max);
    EXPECT_LE(box.rel(), 1e-4) << "eval boxes";
    EXPECT_LE(cls.rel(), 1e-4) << "eval scores";
  }
  const double eval_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  // ---- train: raw maps, BN buffers, gradients ----------------------------------
  t0 = std::chrono::steady_clock::now();
  model.train();
  std::vector<Tensor> maps;
  if (with_backward) {
    maps = model.forward(x).maps;
  } else {
    NoGradGuard ng;
    maps = model.forward(x).maps;
  }
  ASSERT_EQ(maps.size(), 3u);
  for (size_t l = 0; l < 3; ++l) {
    const Tensor ref = load_npy(dir + "/map" + std::to_string(l) + ".npy");
    ASSERT_EQ(maps[l].shape(), ref.shape()) << "level " << l;
    const RelErr e = rel_err(maps[l], ref);
    std::printf("%s_%lld train map%zu %s: max err %.3g (rel %.3g of %.4g)\n", tag.c_str(),
                static_cast<long long>(imgsz), l, shape_str(ref.shape()).c_str(), e.err, e.rel(), e.ref_max);
    EXPECT_LE(e.rel(), 1e-4) << "train map " << l;
  }
  {
    const SafetensorsFile buffers = read_safetensors(dir + "/buffers.safetensors");
    double worst = 0;
    std::string worst_name;
    for (const auto& [name, t] : model.named_buffers()) {
      const Tensor* ref = buffers.find(name);
      ASSERT_NE(ref, nullptr) << name;
      const double r = rel_err(t, *ref).rel();
      if (r > worst) worst = r, worst_name = name;
    }
    std::printf("%s_%lld BN buffers after the step: worst rel err %.3g (%s)\n", tag.c_str(),
                static_cast<long long>(imgsz), worst, worst_name.c_str());
    EXPECT_LE(worst, 1e-4) << worst_name;
  }
  if (with_backward) {
    std::vector<Tensor> cots;
    for (size_t l = 0; l < 3; ++l) cots.push_back(load_npy(dir + "/cot" + std::to_string(l) + ".npy"));
    model.zero_grad();
    run_backward(maps, cots);
    const SafetensorsFile grads = read_safetensors(dir + "/grads.safetensors");
    const NamedTensors params = model.named_parameters(true);
    ASSERT_EQ(grads.tensors.size(), params.size());
    double worst = 0;
    std::string worst_name;
    for (const auto& [name, p] : params) {
      const Tensor* ref = grads.find(name);
      ASSERT_NE(ref, nullptr) << name;
      ASSERT_TRUE(p.grad().defined()) << name << " got no gradient";
      const RelErr e = rel_err(p.grad(), *ref);
      EXPECT_LT(e.rel(), 1e-3) << name << ": max err " << e.err << " of " << e.ref_max;
      if (e.rel() > worst) worst = e.rel(), worst_name = name;
    }
    std::printf("%s_%lld gradients of %zu tensors: worst rel err %.3g (%s)\n", tag.c_str(),
                static_cast<long long>(imgsz), params.size(), worst, worst_name.c_str());
  }
  const double train_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("%s_%lld engine time: eval forward %.2f s, train forward%s %.2f s\n", tag.c_str(),
              static_cast<long long>(imgsz), eval_s, with_backward ? "+backward" : "", train_s);
}

// Backward for one size per (scale, nc), so each scale sees both class
// counts and both sizes with gradients (BACKWARD in the script).
TEST(YoloV8Parity, n80_640) { run_case('n', 80, 640, true); }
TEST(YoloV8Parity, n80_672) { run_case('n', 80, 672, false); }
TEST(YoloV8Parity, n31_640) { run_case('n', 31, 640, false); }
TEST(YoloV8Parity, n31_672) { run_case('n', 31, 672, true); }
TEST(YoloV8Parity, s80_640) { run_case('s', 80, 640, false); }
TEST(YoloV8Parity, s80_672) { run_case('s', 80, 672, true); }
TEST(YoloV8Parity, s31_640) { run_case('s', 31, 640, true); }
TEST(YoloV8Parity, s31_672) { run_case('s', 31, 672, false); }

}  // namespace
}  // namespace auxft::nn
