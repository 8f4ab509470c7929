// Issue 14 item 3 on the library side: every option checked with its rule
// before any data is read, the warm-up fitted to short runs, and --resume
// finding its run from a directory, a weights file or the newest run.
#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <thread>

#include "tests/support/temp_dirs.h"
#include "train/schedule.h"
#include "train/train_options.h"

namespace auxft::train {
namespace {

namespace fs = std::filesystem;

std::string error_of(const TrainOptions& o) {
  try {
    check_options(o);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(TrainHabits, ImageSizeRuleIsInTheMessage) {
  TrainOptions o;  // distillation with the online built-in oracle
  o.imgsz = 200;
  EXPECT_EQ(error_of(o), "train: --imgsz 200: with an oracle the size must be a multiple of 32 and 14 (224, 448, 672)");
  o.imgsz = 448;
  EXPECT_EQ(error_of(o), "");
  o.imgsz = 96;  // a multiple of 32, not of 14
  EXPECT_NE(error_of(o), "");
  o.distill = false;
  EXPECT_EQ(error_of(o), "");
  o.imgsz = 200;
  EXPECT_EQ(error_of(o),
            "train: --imgsz 200: the size must be a multiple of 32, the largest YOLOv8 stride (e.g. 192 or 224)");
  o.distill = true;
  o.oracle_cache = "some/cache";  // the cache decides its size (checked when it is opened)
  o.imgsz = 64;
  EXPECT_EQ(error_of(o), "");
}

TEST(TrainHabits, IntegerRulesAreCheckedForApiCallersToo) {
  auto with = [](auto set) {
    TrainOptions o;
    set(o);
    return error_of(o);
  };
  EXPECT_EQ(with([](TrainOptions& o) { o.batch = 0; }), "train: --batch 0: must be >= 1");
  EXPECT_EQ(with([](TrainOptions& o) { o.epochs = -3; }), "train: --epochs -3: must be >= 1");
  EXPECT_EQ(with([](TrainOptions& o) { o.val_period = 0; }), "train: --val-period 0: must be >= 1");
  EXPECT_EQ(with([](TrainOptions& o) { o.warmup_iters = -1; }), "train: --warmup-iters -1: must be >= 0");
  EXPECT_EQ(with([](TrainOptions& o) { o.max_batches = -2; }), "train: --max-batches -2: must be >= 0");
  EXPECT_EQ(with([](TrainOptions& o) { o.patience = -1; }), "train: --patience -1: must be >= 0");
  EXPECT_EQ(with([](TrainOptions& o) { o.save_period = -2; }), "train: --save-period -2: must be >= -1");
  EXPECT_EQ(with([](TrainOptions& o) { o.imgsz = 8192; }), "train: --imgsz 8192: must be in [32, 4096]");
  EXPECT_EQ(with([](TrainOptions& o) { o.workers = 300; }), "train: workers 300 is out of range: must be between 0 and 256");
  EXPECT_EQ(with([](TrainOptions& o) { o.lr = 0; }), "train: --lr must be a finite number > 0, got 0");
  EXPECT_EQ(with([](TrainOptions& o) { o.save_period = -1, o.patience = 0, o.warmup_iters = 0; }), "");
}

TEST(TrainHabits, ShortRunWarmsUpOverATenthAndReachesTheLr) {
  TrainOptions o;
  o.explicit_options = std::set<std::string>{"data", "epochs", "batch"};  // --warmup-iters left at 1000
  // The run: --epochs 3 --batch 8, 19 batches an epoch.
  const int64_t total = 57;
  EXPECT_LT((WarmupCosine{1000, total, 1e-6}.peak_factor()), 1.5e-2);  // what it was: lr below 1.4e-5 at lr 1e-3
  const int64_t w = warmup_for_run(o, total, false);
  EXPECT_EQ(w, 6);  // round(57 / 10)
  EXPECT_GT((WarmupCosine{w, total, 1e-6}.peak_factor()), 0.95);
  // A run of at least 5x the warm-up keeps the reference's 1000.
  EXPECT_EQ(warmup_for_run(o, 5000, false), 1000);
  EXPECT_EQ(warmup_for_run(o, 4999, false), 500);
  // Given explicitly (and for API callers, who give everything) it stays as asked.
  o.explicit_options->insert("warmup-iters");
  EXPECT_EQ(warmup_for_run(o, total, false), 1000);
  o.explicit_options.reset();
  EXPECT_EQ(warmup_for_run(o, total, false), 1000);
  // Shrinking twice (a resumed run reads the shrunk value back) changes nothing.
  TrainOptions again;
  again.explicit_options = std::set<std::string>{};
  again.warmup_iters = 1;
  EXPECT_EQ(warmup_for_run(again, 3, false), 1);
  again.warmup_iters = w;
  EXPECT_EQ(warmup_for_run(again, total, false), w);
}

// A run directory with an args.yaml and a resume state (its content unused here).
fs::path fake_run(const fs::path& dir, int64_t epochs) {
  fs::create_directories(dir / "weights");
  TrainOptions o;
  o.data = (dir / "data.yaml").string();
  o.epochs = epochs;
  o.imgsz = 224;
  o.lr = 0.7;
  write_args_yaml((dir / "args.yaml").string(), o);
  std::ofstream(dir / "weights" / "last_state.safetensors") << "state";
  std::ofstream(dir / "weights" / "last.safetensors") << "model";
  return dir;
}

TEST(TrainHabits, ResumeFindsTheRunFromADirectoryAFileOrTheNewest) {
  const fs::path project = auxft::testing::process_temp_dir("train_habits_resume") / "runs";
  const fs::path older = fake_run(project / "train", 3);
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const fs::path newer = fake_run(project / "train2", 5);
  TrainOptions given;
  given.resume = true;
  given.project = project.string();
  given.explicit_options = std::set<std::string>{"resume", "project"};
  EXPECT_EQ(run_to_resume(given), newer.string());
  given.resume_from = (older / "weights" / "last.safetensors").string();
  EXPECT_EQ(run_to_resume(given), older.string());
  const TrainOptions r = resume_options(given);
  EXPECT_EQ(r.out, older.string());
  EXPECT_EQ(r.epochs, 3);
  EXPECT_EQ(r.lr, 0.7);
  EXPECT_EQ(r.imgsz, 224);
  EXPECT_EQ(r.data, (older / "data.yaml").string());
  given.resume_from = newer.string();
  EXPECT_EQ(resume_options(given).epochs, 5);
  // Harmless options are taken; ones that change the training are listed, run value -> given value.
  given.explicit_options->insert({"workers", "epochs", "batch", "lr"});
  given.workers = 0, given.epochs = 4, given.batch = 2, given.lr = 0.5;
  try {
    resume_options(given);
    FAIL() << "changed options accepted";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("\n  --epochs: 5 -> 4\n"), std::string::npos) << msg;
    EXPECT_NE(msg.find("\n  --batch: 16 -> 2\n"), std::string::npos) << msg;
    EXPECT_NE(msg.find("\n  --lr: 0.7 -> 0.5\n"), std::string::npos) << msg;
    EXPECT_EQ(msg.find("--workers:"), std::string::npos) << msg;
  }
  given.explicit_options = std::set<std::string>{"resume", "workers", "patience"};
  given.patience = 7;
  const TrainOptions ok = resume_options(given);
  EXPECT_EQ(ok.workers, 0);
  EXPECT_EQ(ok.patience, 7);
  EXPECT_EQ(ok.batch, 16);
  given.resume_from = (project / "nowhere").string();
  EXPECT_THROW(run_to_resume(given), std::runtime_error);
  given.resume_from = (project / "train" / "args.yaml").string();  // not in weights/
  EXPECT_THROW(run_to_resume(given), std::runtime_error);
  given.resume_from.clear();
  given.project = (project / "empty").string();
  EXPECT_THROW(run_to_resume(given), std::runtime_error);
}

TEST(TrainHabits, RunDirIsProjectNameUnlessOut) {
  TrainOptions o;
  EXPECT_EQ(run_dir_base(o), "runs/detect/train");
  o.name = "exp";
  EXPECT_EQ(run_dir_base(o), "runs/detect/exp");
  o.out = "x/y";
  EXPECT_EQ(run_dir_base(o), "x/y");
}

}  // namespace
}  // namespace auxft::train
