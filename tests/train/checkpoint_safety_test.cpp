// The trainer's checkpoints under failure: a NaN stop keeps the last good
// checkpoint (nothing non-finite is ever written), a kill at any rename of a
// run leaves files that --resume completes bit for bit, a lost best or last
// file is re-written from last_state, a resume with changed options is
// refused, and states of older runs (no model inside) still resume.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>

#include "nn/safetensors.h"
#include "tests/support/checkpoint_compare.h"
#include "tests/train/train_fixture.h"
#include "train/checkpoint.h"
#include "train/trainer.h"

namespace auxft::train {
namespace {

namespace fs = std::filesystem;
using auxft::testing::expect_same_tensors;

// 2 images at 224 px (the smallest size the oracle's patch 14 and the stride
// 32 allow), batch 1: two steps per epoch, validated every epoch.
TrainOptions quick_run(const std::string& data, const std::string& cache, const fs::path& out) {
  TrainOptions o;
  o.data = data;
  o.oracle_cache = cache;
  o.imgsz = 224;
  o.batch = 1;
  o.epochs = 2;
  o.workers = 1;
  o.warmup_iters = 0;
  o.out = out.string();
  o.exist_ok = true;
  return o;
}

const testing::TrainerFixture& quick_fixture() { return testing::trainer_fixture(2, 224); }

TrainOptions quick_run(const std::string& name) {
  const auto& f = quick_fixture();
  return quick_run(f.yaml, f.cache, f.dir / "runs" / name);
}

fs::path weights(const TrainOptions& o, const char* name) { return fs::path(o.out) / "weights" / name; }

// The uninterrupted run every interrupted one must end equal to (made once).
const TrainOptions& straight_run() {
  static const TrainOptions o = [] {
    TrainOptions s = quick_run("straight");
    train(s);
    return s;
  }();
  return o;
}

std::string read_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

std::string meta_epoch(const fs::path& p) { return nn::read_safetensors(p.string()).metadata.at("epoch"); }

void expect_finite_file(const fs::path& p) {
  ASSERT_TRUE(fs::exists(p)) << p;
  const nn::SafetensorsFile f = nn::read_safetensors(p.string(), DType::f64);
  ASSERT_FALSE(f.tensors.empty()) << p;
  EXPECT_EQ(first_non_finite(f.tensors), "") << p;
}

// "<name>.tmp.<pid>" (or any other ".tmp." name) in the run dir and weights/.
std::vector<std::string> temp_files(const fs::path& run) {
  std::vector<std::string> found;
  for (const fs::path& d : {run, run / "weights"})
    if (fs::is_directory(d))
      for (const auto& e : fs::directory_iterator(d))
        if (e.path().filename().string().find(".tmp") != std::string::npos) found.push_back(e.path().string());
  return found;
}

// Trains epoch 1, then a NaN loss at the first iteration of epoch 2 stops the run.
void stop_after_epoch_one(const TrainOptions& o) {
  TrainHooks hooks;
  hooks.on_loss = [](int64_t epoch, int64_t, double& loss) { loss += epoch == 1 ? std::nan("") : 0.0; };
  EXPECT_THROW(train(o, hooks), std::runtime_error);
  ASSERT_EQ(meta_epoch(weights(o, "last_state.safetensors")), "1");
}

void poison(const std::vector<Tensor>& params) { params.at(0).data<float>()[0] = std::nanf(""); }

TEST(TrainerSafety, non_finite_or_non_positive_lr_is_refused_before_anything_is_written) {
  for (double lr : {std::nan(""), std::numeric_limits<double>::infinity(), 0.0, -1e-3}) {
    TrainOptions o = quick_run("bad_lr");
    fs::remove_all(o.out);
    o.lr = lr;
    try {
      train(o);
      FAIL() << "lr " << lr << " was accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("--lr must be a finite number > 0"), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(o.out)) << "lr " << lr;
  }
  TrainOptions o = quick_run("bad_wd");
  o.weight_decay = std::nan("");
  EXPECT_THROW(train(o), std::invalid_argument);
}

// The case: a healthy run goes NaN after a good epoch. The good
// checkpoint stays on disk byte for byte, and the message says where it is.
TEST(TrainerSafety, nan_loss_keeps_the_checkpoint_of_the_last_completed_epoch) {
  TrainOptions o = quick_run("nan_keeps");
  o.epochs = 3;
  std::string last_before, state_before;
  TrainHooks hooks;
  hooks.on_batch_end = [&](int64_t epoch, int64_t iter, const std::vector<Tensor>& params) {
    if (epoch != 1 || iter != 0) return;
    last_before = read_bytes(weights(o, "last.safetensors"));
    state_before = read_bytes(weights(o, "last_state.safetensors"));
    poison(params);  // the next forward gives a NaN loss
  };
  try {
    train(o, hooks);
    FAIL() << "trained on through a NaN loss";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("loss is NaN at epoch 2, iteration 2"), std::string::npos) << msg;
    EXPECT_NE(msg.find("kept " + weights(o, "last.safetensors").string() + " from epoch 1"), std::string::npos) << msg;
  }
  ASSERT_FALSE(last_before.empty());
  EXPECT_TRUE(read_bytes(weights(o, "last.safetensors")) == last_before) << "last.safetensors was rewritten";
  EXPECT_TRUE(read_bytes(weights(o, "last_state.safetensors")) == state_before) << "last_state was rewritten";
  expect_finite_file(weights(o, "last.safetensors"));
  expect_finite_file(weights(o, "last_state.safetensors"));
  // And the run resumes from it to the end.
  o.resume = true;
  train(o);
  EXPECT_EQ(meta_epoch(weights(o, "last.safetensors")), "3");
  expect_finite_file(weights(o, "last_state.safetensors"));
}

// A finite loss until the end of the epoch, but the last step made the weights NaN.
TEST(TrainerSafety, nan_weights_at_the_end_of_an_epoch_are_never_saved) {
  TrainOptions o = quick_run("nan_weights");
  o.epochs = 3;
  std::string state_before;
  TrainHooks hooks;
  hooks.on_batch_end = [&](int64_t epoch, int64_t iter, const std::vector<Tensor>& params) {
    if (epoch != 1 || iter != 1) return;
    state_before = read_bytes(weights(o, "last_state.safetensors"));
    poison(params);
  };
  try {
    train(o, hooks);
    FAIL() << "saved or trained on with NaN weights";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("holds NaN or Inf after epoch 2"), std::string::npos) << msg;
    EXPECT_NE(msg.find("from epoch 1"), std::string::npos) << msg;
  }
  ASSERT_FALSE(state_before.empty());
  EXPECT_TRUE(read_bytes(weights(o, "last_state.safetensors")) == state_before) << "last_state was rewritten";
  EXPECT_EQ(meta_epoch(weights(o, "last.safetensors")), "1");
  expect_finite_file(weights(o, "last.safetensors"));
}

TEST(TrainerSafety, nan_weights_in_the_first_epoch_write_nothing) {
  TrainOptions o = quick_run("nan_first");
  fs::remove_all(o.out);
  TrainHooks hooks;
  hooks.on_batch_end = [](int64_t epoch, int64_t iter, const std::vector<Tensor>& params) {
    if (epoch == 0 && iter == 0) poison(params);
  };
  try {
    train(o, hooks);
    FAIL() << "trained on through a NaN loss";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("nothing saved"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(weights(o, "last.safetensors")));
  EXPECT_FALSE(fs::exists(weights(o, "last_state.safetensors")));
}

TEST(TrainerResume, changed_options_are_refused_naming_the_option) {
  TrainOptions o = quick_run("changed");
  stop_after_epoch_one(o);
  o.resume = true;
  auto refused = [&](TrainOptions changed, const std::string& expected) {
    try {
      train(changed);
      ADD_FAILURE() << "resumed with a changed option, expected: " << expected;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  };
  TrainOptions c = o;
  c.imgsz = 96;
  refused(c, "--imgsz: 224 -> 96");
  c = o;
  c.batch = 4;
  refused(c, "--batch: 1 -> 4");
  c = o;
  c.optimizer = "sgd";
  c.ema = "none";
  refused(c, "--optimizer: adam -> sgd");
  refused(c, "--ema: blend -> none");
  c = o;
  c.data = (fs::path(o.out) / "another" / "data.yaml").string();
  refused(c, "--data: " + o.data + " -> " + c.data);
  c = o;
  c.epochs = 5;  // fixed at the start, as ultralytics
  refused(c, "--epochs: 2 -> 5");
  // Only explicit options count (the CLI's): a default imgsz is the run's own;
  // --workers may change. This resumes and finishes the run.
  c = o;
  c.explicit_options = std::set<std::string>{"workers"};
  c.imgsz = 672;
  c.data = "";
  c.workers = 2;
  train(c);
  EXPECT_EQ(meta_epoch(weights(o, "last.safetensors")), "2");
  EXPECT_EQ(nn::read_safetensors(weights(o, "last.safetensors").string()).metadata.at("imgsz"), "224");
}

TEST(TrainerResume, resume_options_come_from_args_yaml) {
  const fs::path dir = fs::path(::testing::TempDir()) / ("resume_options_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  auxft::testing::remove_at_exit(dir);
  TrainOptions run = quick_run("unused", "unused_cache", dir);
  run.lr = 1.0 / 3.0;  // needs every digit in args.yaml (the shortest round-trip form) to resume bit for bit
  run.model_scale = "s";
  write_args_yaml((dir / "args.yaml").string(), run);
  TrainOptions given;  // the CLI's defaults, nothing given but --out and --resume
  given.out = dir.string();
  given.resume = true;
  given.explicit_options = std::set<std::string>{"out", "resume"};
  TrainOptions r = resume_options(given);
  EXPECT_EQ(r.data, run.data);
  EXPECT_EQ(r.imgsz, 224);
  EXPECT_EQ(r.batch, 1);
  EXPECT_EQ(r.lr, 1.0 / 3.0);
  EXPECT_EQ(r.model_scale, "s");
  EXPECT_TRUE(r.resume);
  given.explicit_options = std::set<std::string>{"imgsz", "model", "lr"};
  given.imgsz = 224;
  given.model_scale = "s";
  given.lr = 0.25;
  try {
    resume_options(given);
    FAIL() << "a changed --lr was accepted";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("--lr: 0.3333333333333333 -> 0.25"), std::string::npos) << msg;
    EXPECT_EQ(msg.find("--imgsz"), std::string::npos) << msg;
    EXPECT_NE(msg.find((dir / "args.yaml").string()), std::string::npos) << msg;
  }
  given.out = (dir / "nowhere").string();
  EXPECT_THROW(resume_options(given), std::runtime_error);
}

// A crash between the writes (or a disk that filled up) can leave last and
// best missing; the state holds the model, so resume writes them back.
TEST(TrainerResume, lost_last_and_best_are_rewritten_from_the_state) {
  TrainOptions o = quick_run("lost_files");
  stop_after_epoch_one(o);
  ASSERT_EQ(meta_epoch(weights(o, "best.safetensors")), "1");  // epoch 1 is the first validated: the best
  const std::string last_before = read_bytes(weights(o, "last.safetensors"));
  fs::remove(weights(o, "last.safetensors"));
  fs::remove(weights(o, "best.safetensors"));
  o.resume = true;
  bool checked = false;
  TrainHooks hooks;
  hooks.on_batch_end = [&](int64_t epoch, int64_t iter, const std::vector<Tensor>&) {
    if (epoch != 1 || iter != 0) return;
    checked = true;
    EXPECT_TRUE(read_bytes(weights(o, "last.safetensors")) == last_before) << "last.safetensors not rewritten as it was";
    ASSERT_TRUE(fs::exists(weights(o, "best.safetensors")));
    EXPECT_EQ(meta_epoch(weights(o, "best.safetensors")), "1");
  };
  train(o, hooks);
  EXPECT_TRUE(checked);
  expect_same_tensors(weights(straight_run(), "last.safetensors"), weights(o, "last.safetensors"));
  expect_finite_file(weights(o, "best.safetensors"));
}

// Runs of older versions: last_state without the model, which then comes from
// last.safetensors, and only when both are of the same epoch.
TEST(TrainerResume, older_state_without_model_resumes_from_last) {
  TrainOptions o = quick_run("older_state");
  stop_after_epoch_one(o);
  const fs::path state = weights(o, "last_state.safetensors"), last = weights(o, "last.safetensors");
  nn::SafetensorsFile s = nn::read_safetensors(state.string(), DType::f64);
  nn::NamedTensors without_model;
  for (auto& kv : s.tensors)
    if (kv.first.rfind("model/", 0) != 0) without_model.push_back(kv);
  ASSERT_LT(without_model.size(), s.tensors.size());
  s.metadata.erase("best_epoch");
  s.metadata.erase("format");
  nn::write_safetensors(state.string(), without_model, s.metadata);
  // From another epoch: refused, as before.
  nn::SafetensorsFile l = nn::read_safetensors(last.string(), DType::f64);
  const std::string last_bytes = read_bytes(last);
  auto meta = l.metadata;
  meta["epoch"] = "0";
  nn::write_safetensors(last.string(), l.tensors, meta);
  o.resume = true;
  try {
    train(o);
    FAIL() << "resumed from files of different epochs";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("is from epoch 0 but"), std::string::npos) << e.what();
  }
  std::ofstream(last, std::ios::binary | std::ios::trunc) << last_bytes;
  train(o);
  expect_same_tensors(weights(straight_run(), "last.safetensors"), last);
  expect_same_tensors(weights(straight_run(), "best.safetensors"), weights(o, "best.safetensors"));
}

// Run in a child process by the next test, with AUXFT_FAULT_KILL_AT_RENAME set:
// it SIGKILLs itself before its Nth rename (util/atomic_file.h).
TEST(TrainerKill, DISABLED_ChildTrains) {
  const char* data = std::getenv("AUXFT_TRAIN_CHILD_DATA");
  const char* cache = std::getenv("AUXFT_TRAIN_CHILD_CACHE");
  const char* out = std::getenv("AUXFT_TRAIN_CHILD_OUT");
  ASSERT_TRUE(data && cache && out);
  train(quick_run(data, cache, out));
}

// The wait status of a child training killed at its nth rename.
int run_killed_child(const TrainOptions& o, int n) {
  const std::string cmd = "AUXFT_FAULT_KILL_AT_RENAME=" + std::to_string(n) + " AUXFT_TRAIN_CHILD_DATA='" + o.data +
                          "' AUXFT_TRAIN_CHILD_CACHE='" + o.oracle_cache + "' AUXFT_TRAIN_CHILD_OUT='" + o.out +
                          "' /proc/" + std::to_string(::getpid()) +
                          "/exe --gtest_also_run_disabled_tests --gtest_filter=TrainerKill.DISABLED_ChildTrains"
                          " >/dev/null 2>&1";
  return std::system(cmd.c_str());
}

bool killed(int status) {
  return (WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) ||
         (WIFEXITED(status) && WEXITSTATUS(status) == 128 + SIGKILL);  // when sh did not exec the child
}

// A kill before each rename of a run in turn (args.yaml, then per epoch
// results.csv, results.png, last_state, last, best), then --resume (or a new
// start when no epoch was saved): every time the run ends complete, finite,
// without temp files, and equal to the uninterrupted run.
TEST(TrainerKill, every_kill_at_a_rename_resumes_to_the_uninterrupted_result) {
  const TrainOptions& straight = straight_run();
  int kills = 0;
  for (int n = 1; n < 40; ++n) {
    SCOPED_TRACE("killed before rename " + std::to_string(n));
    TrainOptions o = quick_run("kill_" + std::to_string(n));
    fs::remove_all(o.out);
    const int status = run_killed_child(o, n);
    if (status == 0) break;  // the run has fewer renames: done
    ASSERT_TRUE(killed(status)) << "child status " << status;
    ++kills;
    o.resume = true;
    try {
      train(o);
    } catch (const std::runtime_error& e) {
      // Killed before its first checkpoint: nothing to resume, it starts again.
      const std::string msg = e.what();
      ASSERT_FALSE(fs::exists(weights(o, "last_state.safetensors"))) << msg;
      EXPECT_TRUE(msg.find("finish at least one epoch") != std::string::npos ||
                  msg.find("args.yaml missing") != std::string::npos) << msg;
      o.resume = false;
      train(o);
    }
    for (const char* name : {"last.safetensors", "last_state.safetensors", "best.safetensors"})
      expect_finite_file(weights(o, name));
    EXPECT_EQ(temp_files(o.out), std::vector<std::string>{});
    expect_same_tensors(weights(straight, "last.safetensors"), weights(o, "last.safetensors"));
    expect_same_tensors(weights(straight, "last_state.safetensors"), weights(o, "last_state.safetensors"));
    EXPECT_EQ(meta_epoch(weights(o, "last_state.safetensors")), "2");
    o.resume = true;
    try {
      train(o);
      ADD_FAILURE() << "a finished run resumed";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("nothing to resume"), std::string::npos) << e.what();
    }
    fs::remove_all(o.out);
  }
  EXPECT_GE(kills, 9) << "expected args.yaml + 4-5 renames per epoch";
}

}  // namespace
}  // namespace auxft::train
