// Issue 15 item 4 for `auxft personalize enroll` and `auxft export`: the
// command really killed (SIGKILL from outside) at random instants, and at its
// renames (AUXFT_FAULT_KILL_AT_RENAME, util/atomic_file.h). After every kill
// the file it replaces is whole: the prototype store loads and holds every
// enroll that exited 0 (and none twice); an export's output is absent, the old
// file or the uninterrupted export byte for byte, and loads with the
// model-file loader. The next run removes the killed run's temp file. The
// delays come from a seed printed with every failure (AUXFT_KILL_SEED replays).
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <iterator>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "export/detector.h"
#include "personalize/store.h"
#include "tests/apps/cli_child.h"
#include "tests/support/temp_dirs.h"
#include "tests/support/tiny_models.h"

namespace {

namespace fs = std::filesystem;
using namespace auxft;
using auxft::testing::CliChild;

const std::vector<std::string> kEnv = {"OMP_NUM_THREADS=1"};

bool killed(int status) { return WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL; }
bool exited_ok(int status) { return WIFEXITED(status) && WEXITSTATUS(status) == 0; }

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

struct ChildRun {
  int status = 0;
  double ms = 0;  // until it exited or was killed
};

// Runs the CLI; with kill_ms, SIGKILLs it after that many milliseconds.
ChildRun run_child(const std::vector<std::string>& args, const fs::path& log, std::optional<int> kill_ms,
              const std::vector<std::string>& env = kEnv) {
  const auto t0 = std::chrono::steady_clock::now();
  const CliChild c = auxft::testing::start_cli(args, log, env);
  if (kill_ms) {
    std::this_thread::sleep_for(std::chrono::milliseconds(*kill_ms));
    ::kill(c.pid, SIGKILL);
  }
  const int status = auxft::testing::wait_child(c);
  return {status, ms_since(t0)};
}

// The kill delays: 0.1 to 1.0 times the latest run that finished, seeded
// (AUXFT_KILL_SEED replays the fractions). A run here is mostly a process
// start, whose time swings (x2 and more) with the machine's load: following
// the latest finished run keeps most kills inside a run, while some runs
// still finish and the rename hook hits the commit itself.
class KillDelays {
 public:
  explicit KillDelays(double run_ms) : seed_(pick_seed()), rng_(seed_), run_ms_(run_ms) {}
  unsigned seed() const { return seed_; }
  int next() { return static_cast<int>(std::uniform_real_distribution<double>(0.1, 1.0)(rng_) * run_ms_); }
  void finished_in(double ms) { run_ms_ = ms; }
  double run_ms() const { return run_ms_; }

 private:
  static unsigned pick_seed() {
    const char* env = std::getenv("AUXFT_KILL_SEED");
    return env ? static_cast<unsigned>(std::strtoul(env, nullptr, 10)) : std::random_device{}();
  }
  unsigned seed_;
  std::mt19937 rng_;
  double run_ms_;
};

// The file's bytes; nullopt when it does not exist.
std::optional<std::string> bytes_of(const fs::path& p) {
  if (!fs::exists(p)) return std::nullopt;
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The temp files "<path>.tmp.*" beside path.
std::vector<std::string> temps_of(const fs::path& path) {
  std::vector<std::string> found;
  const std::string prefix = path.filename().string() + ".tmp.";
  for (const auto& e : fs::directory_iterator(path.parent_path()))
    if (e.path().filename().string().rfind(prefix, 0) == 0) found.push_back(e.path().filename().string());
  return found;
}

// name -> count of the store (loaded with the store's own loader); empty when absent.
std::map<std::string, int64_t> store_counts(const fs::path& store) {
  std::map<std::string, int64_t> counts;
  if (!fs::exists(store)) return counts;
  for (const personalize::StoreInstance& i : personalize::PrototypeStore::load(store.string()).instances)
    counts[i.name] = i.count;
  return counts;
}

std::vector<std::string> enroll_args(const fs::path& model, const fs::path& store, const fs::path& img, int k) {
  return {"personalize", "enroll", "--model", model.string(), "--store", store.string(), "--features", "last",
          "--imgsz", "64", "--threads", "1", "--image", img.string(), "--box",
          std::to_string(2 + k % 7) + ",4,40,40", "--name", "p" + std::to_string(k % 3), "--coarse", "cat"};
}

}  // namespace

// 14 enrolls into one store, each killed after a random delay (KillDelays),
// one of them exactly at its store rename: an enroll that exited 0 is in the
// store; a killed one left the old store byte for byte, or
// (killed after its rename) the store with its vector; never more.
TEST(KillRandom, EnrollKilledAtRandomInstantsKeepsEveryFinishedEnroll) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("kill_random_enroll");
  const fs::path model = auxft::testing::write_tiny_detector(dir), store = dir / "store.json", img = dir / "a.png";
  cv::Mat pic(48, 64, CV_8UC3, cv::Scalar(40, 90, 160));
  pic(cv::Rect(30, 10, 28, 30)).setTo(cv::Scalar(0, 0, 255));
  ASSERT_TRUE(cv::imwrite(img.string(), pic));
  std::map<std::string, int64_t> expected;  // what the store must hold
  // Two uninterrupted enrolls, the second timed: the kills fall around its duration.
  double enroll_ms = 0;
  for (int k : {0, 3}) {
    const ChildRun r = run_child(enroll_args(model, store, img, k), dir / "log", std::nullopt);
    ASSERT_TRUE(exited_ok(r.status)) << auxft::testing::read_log(dir / "log");
    ++expected["p" + std::to_string(k % 3)];
    enroll_ms = r.ms;
  }
  KillDelays delays(enroll_ms);
  SCOPED_TRACE("AUXFT_KILL_SEED=" + std::to_string(delays.seed()) + " (one enroll " + std::to_string(enroll_ms) + " ms)");
  std::printf("one enroll: %.0f ms\n", enroll_ms);
  int exited = 2, kills = 0, kills_after_commit = 0;
  for (int k = 1; k <= 14; ++k) {
    const std::optional<std::string> before = bytes_of(store);
    const std::vector<std::string> args = enroll_args(model, store, img, k);
    const std::string name = "p" + std::to_string(k % 3);
    const bool at_rename = k == 7;  // the store's rename is the enroll's first and only one
    const int ms = delays.next();
    const ChildRun r = at_rename ? run_child(args, dir / "log", std::nullopt, {"OMP_NUM_THREADS=1", "AUXFT_FAULT_KILL_AT_RENAME=1"})
                            : run_child(args, dir / "log", ms);
    const int status = r.status;
    std::map<std::string, int64_t> now;
    ASSERT_NO_THROW(now = store_counts(store)) << "after enroll " << k;
    if (exited_ok(status)) {
      ++exited;
      ++expected[name];
      delays.finished_in(r.ms);
      EXPECT_EQ(temps_of(store), std::vector<std::string>{}) << "a finished enroll left a temp file";
    } else {
      ASSERT_TRUE(killed(status)) << "enroll " << k << ": " << auxft::testing::read_log(dir / "log");
      ++kills;
      if (bytes_of(store) != before) {  // killed after its rename: the store has the new vector
        ++kills_after_commit;
        ++expected[name];
      }
      if (at_rename) {
        EXPECT_EQ(bytes_of(store), before) << "killed before the rename, yet the store changed";
        EXPECT_EQ(temps_of(store).size(), 1u) << "the hook did not stop the enroll between write and rename";
      }
      std::printf("enroll %d killed %s, store %s\n", k, at_rename ? "at its rename" : ("after " + std::to_string(ms) + " ms").c_str(),
                  bytes_of(store) == before ? "unchanged" : "with the new vector");
    }
    EXPECT_EQ(now, expected) << "after enroll " << k;
    if (::testing::Test::HasFailure()) return;
  }
  // One more, uninterrupted: it removes what killed enrolls left.
  ASSERT_TRUE(exited_ok(run_child(enroll_args(model, store, img, 15), dir / "log", std::nullopt).status));
  ++exited;
  ++expected["p0"];
  EXPECT_EQ(store_counts(store), expected);
  int64_t total = 0;
  for (const auto& [n, c] : store_counts(store)) total += c;
  EXPECT_EQ(total, exited + kills_after_commit);
  EXPECT_EQ(temps_of(store), std::vector<std::string>{});
  EXPECT_GE(kills, 4) << "the delays were too long to kill the enrolls often";
  std::printf("%d enrolls exited 0, %d killed (%d after their rename), store total %lld\n", exited, kills,
              kills_after_commit, static_cast<long long>(total));
}

namespace {

std::vector<std::string> export_args(const fs::path& weights, const fs::path& out) {
  return {"export", "--weights", weights.string(), "--out", out.string()};
}

// The export of `weights` to a fresh file named like `out`, uninterrupted: its bytes.
std::string reference_export(const fs::path& weights, const fs::path& out) {
  fs::remove(out);
  const int status = run_child(export_args(weights, out), out.string() + ".log", std::nullopt).status;
  EXPECT_TRUE(exited_ok(status)) << auxft::testing::read_log(out.string() + ".log");
  const std::string b = bytes_of(out).value_or("");
  fs::remove(out);
  return b;
}

// The output after a killed or finished export: absent (only where it was), the
// old file, or the new one, byte for byte; and a present one loads.
void expect_old_or_new(const fs::path& out, const std::optional<std::string>& old, const std::string& fresh,
                       bool finished) {
  const std::optional<std::string> now = bytes_of(out);
  if (finished) {
    EXPECT_EQ(now, fresh) << "a finished export did not write the new file";
  }
  EXPECT_TRUE(now == old || now == fresh)
      << out << ": " << (now ? std::to_string(now->size()) + " bytes, neither the old nor the new file" : "absent, yet an old file was there");
  if (now) {
    EXPECT_NO_THROW(exporting::load_detector(out.string())) << out;
  }
}

struct ExportFixture {
  fs::path dir, old_weights, new_weights;
};

// Two checkpoints that export to different files: the tiny detector (old) and
// plain YOLOv8n weights (new).
ExportFixture export_fixture(const std::string& name) {
  ExportFixture f;
  f.dir = auxft::testing::fresh_process_temp_dir(name);
  fs::create_directories(f.dir / "old");
  f.old_weights = auxft::testing::write_tiny_detector(f.dir / "old");
  f.new_weights = f.dir / "new.safetensors";
  nn::YoloV8 m({'n', 2, 4, true});
  nn::write_safetensors(f.new_weights.string(), m.state_dict(), nn::yolov8_metadata(m, {"cat", "dog"}));
  return f;
}

// Killed at each rename (AUXFT_FAULT_KILL_AT_RENAME=1, 2, ...) over the old
// file: the old file stays until the run that is not killed, which writes the
// new one and removes the killed runs' temp files. Returns the kills.
int kill_at_each_rename(const ExportFixture& f, const fs::path& out, const std::string& old_bytes,
                        const std::string& new_bytes) {
  std::ofstream(out, std::ios::binary | std::ios::trunc) << old_bytes;
  int renames = 0;
  for (int n = 1; n <= 4; ++n) {
    const std::string hook = "AUXFT_FAULT_KILL_AT_RENAME=" + std::to_string(n);
    const int status = run_child(export_args(f.new_weights, out), f.dir / "log", std::nullopt, {"OMP_NUM_THREADS=1", hook}).status;
    EXPECT_TRUE(killed(status) || exited_ok(status)) << auxft::testing::read_log(f.dir / "log");
    expect_old_or_new(out, old_bytes, new_bytes, exited_ok(status));
    if (!killed(status)) break;
    ++renames;
    EXPECT_EQ(bytes_of(out), old_bytes) << out << " changed before its rename " << n;
    EXPECT_EQ(temps_of(out).size(), 1u) << out << ": the hook did not stop the export between write and rename " << n;
  }
  EXPECT_EQ(bytes_of(out), new_bytes) << out;
  EXPECT_EQ(temps_of(out), std::vector<std::string>{}) << "the finishing export left the killed one's temp file";
  return renames;
}

}  // namespace

// 10 exports killed after random delays (KillDelays), into an absent output
// or over an earlier export; then killed at each rename.
TEST(KillRandom, ExportKilledAtRandomInstantsLeavesNothingTheOldOrTheNewFile) {
  const ExportFixture f = export_fixture("kill_random_export");
  const fs::path out = f.dir / "model.auxft.safetensors";
  const std::string old_bytes = reference_export(f.old_weights, out);
  const auto t0 = std::chrono::steady_clock::now();
  const std::string new_bytes = reference_export(f.new_weights, out);
  const double export_ms = ms_since(t0);
  ASSERT_NE(old_bytes, new_bytes);
  KillDelays delays(export_ms);
  SCOPED_TRACE("AUXFT_KILL_SEED=" + std::to_string(delays.seed()) + " (one export " + std::to_string(export_ms) + " ms)");
  int kills = 0, replaced = 0;
  for (int k = 0; k < 10; ++k) {
    std::optional<std::string> old;
    if (k % 2) {
      std::ofstream(out, std::ios::binary | std::ios::trunc) << old_bytes;
      old = old_bytes;
    } else {
      fs::remove(out);
    }
    const ChildRun r = run_child(export_args(f.new_weights, out), f.dir / "log", delays.next());
    const int status = r.status;
    if (exited_ok(status)) delays.finished_in(r.ms);
    ASSERT_TRUE(killed(status) || exited_ok(status)) << auxft::testing::read_log(f.dir / "log");
    kills += killed(status);
    replaced += bytes_of(out) == new_bytes;
    expect_old_or_new(out, old, new_bytes, exited_ok(status));
    if (::testing::Test::HasFailure()) return;
  }
  EXPECT_GE(kills, 3) << "the delays were too long to kill the exports often";
  std::printf("one export: %.0f ms, at the end %.0f ms; %d of 10 exports killed, %d outputs were the new file\n", export_ms, delays.run_ms(), kills, replaced);
  EXPECT_EQ(kill_at_each_rename(f, out, old_bytes, new_bytes), 1) << "an export commits one file";
}

// The same at each rename for an ONNX export.
TEST(KillRandom, OnnxExportKilledAtEachRenameKeepsTheOldFile) {
  const ExportFixture f = export_fixture("kill_rename_onnx");
  const fs::path out = f.dir / "model.onnx";
  const std::string old_bytes = reference_export(f.old_weights, out);
  const std::string new_bytes = reference_export(f.new_weights, out);
  ASSERT_NE(old_bytes, new_bytes);
  EXPECT_EQ(kill_at_each_rename(f, out, old_bytes, new_bytes), 1) << "an export commits one file";
}
