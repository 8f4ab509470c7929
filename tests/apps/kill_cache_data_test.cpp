// Issue 15 item 4 for `auxft cache-oracle` and `auxft data openimages`: the
// command really killed (SIGKILL from outside) at random instants, N times in
// a row, each time rerun into the same output. After every kill each file
// under a final name is whole: it equals the uninterrupted run's file byte for
// byte (the bookkeeping files aside: the cache's manifest, the importer's
// manifest). After the last, uninterrupted rerun the whole output equals the
// uninterrupted run's and no temp file is left. A rerun into a complete output
// changes nothing; a rerun with other arguments into a partial output is
// refused naming what differs and leaves it as it was (never a mix).
// The delays come from a seed printed with every failure (AUXFT_KILL_SEED
// replays one); each kill prints how far the output had got.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "tests/apps/cli_child.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;
using auxft::testing::CliChild;
using Snapshot = std::map<std::string, std::string>;  // relative path -> bytes

const std::vector<std::string> kEnv = {"OMP_NUM_THREADS=1"};

bool killed(int status) { return WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL; }
bool exited_ok(int status) { return WIFEXITED(status) && WEXITSTATUS(status) == 0; }
bool is_temp(const fs::path& p) { return p.filename().string().find(".tmp.") != std::string::npos; }

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

struct ChildRun {
  int status = 0;
  double ms = 0;  // until it exited or was killed
  std::string log;
};

// Runs the CLI to its end.
ChildRun run_child(const std::vector<std::string>& args, const fs::path& log) {
  const auto t0 = std::chrono::steady_clock::now();
  const int status = auxft::testing::wait_child(auxft::testing::start_cli(args, log, kEnv));
  return {status, ms_since(t0), auxft::testing::read_log(log)};
}

// True while the child runs (it is not reaped).
bool running(const CliChild& c) {
  siginfo_t info{};
  return ::waitid(P_PID, static_cast<id_t>(c.pid), &info, WEXITED | WNOHANG | WNOWAIT) == 0 && info.si_pid == 0;
}

// Starts the CLI and SIGKILLs it once `due()` says so (polled every 5 ms) or
// it has exited by itself.
ChildRun run_and_kill_when(const std::vector<std::string>& args, const fs::path& log,
                           const std::function<bool(double ms)>& due) {
  const auto t0 = std::chrono::steady_clock::now();
  const CliChild c = auxft::testing::start_cli(args, log, kEnv);
  while (running(c) && !due(ms_since(t0))) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const double at = ms_since(t0);
  ::kill(c.pid, SIGKILL);
  const int status = auxft::testing::wait_child(c);
  return {status, at, auxft::testing::read_log(log)};
}

std::string bytes_of(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Every regular file under root, temp files included; `neutral` is replaced
// by "OUT" in each file's text (data.yaml names its own folder).
Snapshot snapshot(const fs::path& root, const std::string& neutral = "") {
  Snapshot s;
  if (!fs::exists(root)) return s;
  for (const auto& e : fs::recursive_directory_iterator(root)) {
    if (!e.is_regular_file()) continue;
    std::string b = bytes_of(e.path());
    for (size_t pos; !neutral.empty() && (pos = b.find(neutral)) != std::string::npos;) b.replace(pos, neutral.size(), "OUT");
    s[fs::relative(e.path(), root).string()] = std::move(b);
  }
  return s;
}

// The files that differ between two snapshots, by name (up to 5; a snapshot
// holds thousands of images, too many to print); temp files left out.
std::string differences(const Snapshot& a, const Snapshot& b) {
  std::vector<std::string> names;
  for (const auto& [name, bytes] : a)
    if (!is_temp(name) && (!b.count(name) || b.at(name) != bytes)) names.push_back(name);
  for (const auto& [name, bytes] : b)
    if (!is_temp(name) && !a.count(name)) names.push_back(name);
  std::string s;
  for (size_t i = 0; i < names.size() && i < 5; ++i) s += (i ? ", " : "") + names[i];
  return names.size() > 5 ? s + ", ... (" + std::to_string(names.size()) + " files)" : s;
}

std::vector<std::string> temps_in(const Snapshot& s) {
  std::vector<std::string> t;
  for (const auto& [name, bytes] : s)
    if (is_temp(name)) t.push_back(name);
  return t;
}

// What one command is: its arguments into an output folder, how far a
// partial output has got (0..1), which files are bookkeeping (rewritten as
// the run goes on, so not compared after a kill), and arguments that differ
// from it with the words the refusal must hold.
struct Command {
  std::function<std::vector<std::string>(const fs::path& out)> args;
  std::function<double(const fs::path& out)> progress;
  std::function<bool(const std::string& rel)> bookkeeping;
  std::function<bool(const fs::path& out)> partial;  // a started, unfinished output the other args must meet
  std::function<std::vector<std::string>(const fs::path& out)> other_args;
  std::vector<std::string> refusal_words;
};

// After a kill: every file under a final name (bookkeeping aside) is the
// uninterrupted run's, byte for byte; at most `max_temps` temp files.
void expect_whole_files(const Snapshot& now, const Snapshot& straight, const Command& cmd, size_t max_temps) {
  for (const auto& [name, bytes] : now) {
    if (is_temp(name) || cmd.bookkeeping(name)) continue;
    const auto it = straight.find(name);
    ASSERT_NE(it, straight.end()) << name << " is not a file of the uninterrupted run";
    EXPECT_TRUE(it->second == bytes) << name << ": " << bytes.size() << " bytes, the uninterrupted run's has "
                                     << it->second.size() << " (torn or different)";
  }
  EXPECT_LE(temps_in(now).size(), max_temps);
}

unsigned kill_seed() {
  const char* env = std::getenv("AUXFT_KILL_SEED");
  return env ? static_cast<unsigned>(std::strtoul(env, nullptr, 10)) : std::random_device{}();
}

// The whole protocol for one command (see the file comment). The kill
// instants, seeded: one in five inside the start-up (a random time up to what
// a rerun of a complete output takes: process start, reading the inputs,
// checking what is there), the others when the output has reached a random
// point of the work left (by `progress`, polled) plus 0-30 ms. Following the
// work rather than the clock keeps every kill inside a run whatever the load
// of the machine (its start-up time swings x2 and more here).
void kill_in_a_row(const Command& cmd, const fs::path& dir, int max_tries, int min_kills) {
  const fs::path straight = dir / "straight", out = dir / "killed", log = dir / "log";
  const ChildRun first = run_child(cmd.args(straight), log);
  ASSERT_TRUE(exited_ok(first.status)) << first.log;
  const Snapshot want = snapshot(straight, straight.string());
  ASSERT_TRUE(temps_in(want).empty()) << temps_in(want).front();
  // A rerun into the complete output: exit 0, nothing changed; it times the floor.
  const ChildRun again = run_child(cmd.args(straight), log);
  ASSERT_TRUE(exited_ok(again.status)) << again.log;
  EXPECT_EQ(differences(snapshot(straight, straight.string()), want), "") << "a rerun into a complete output changed it";
  const double floor_ms = std::min(again.ms, first.ms);

  const unsigned seed = kill_seed();
  SCOPED_TRACE("AUXFT_KILL_SEED=" + std::to_string(seed) + " (uninterrupted run " + std::to_string(first.ms) +
               " ms, rerun of a complete output " + std::to_string(again.ms) + " ms)");
  std::printf("uninterrupted run %.0f ms, rerun of the complete output %.0f ms\n", first.ms, again.ms);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> fraction(0.0, 1.0);
  int kills = 0;
  bool other_args_tried = false;
  for (int k = 0; k < max_tries; ++k) {
    // The first kill lands in the first half of the work, so that a partial output
    // exists for the other-arguments rerun below whatever the later draws.
    const double before = cmd.progress(out), draw = k == 0 ? 0.2 + 0.4 * fraction(rng) : fraction(rng),
                 jitter_ms = 30 * fraction(rng);
    const bool in_startup = draw < 0.2 || before >= 1;  // all there but not finished: the last steps are quick
    const double startup_ms = (in_startup && draw < 0.2 ? draw / 0.2 : draw) * floor_ms;
    const double target = before + (draw - 0.2) / 0.8 * 0.95 * (1 - before);
    double reached_ms = -1;
    const ChildRun r = run_and_kill_when(cmd.args(out), log, [&](double ms) {
      if (in_startup) return ms >= startup_ms;
      if (reached_ms < 0 && cmd.progress(out) >= target) reached_ms = ms;
      return reached_ms >= 0 && ms >= reached_ms + jitter_ms;
    });
    if (!killed(r.status)) {  // it finished before its instant (a target near the end): go on, into a complete output
      ASSERT_TRUE(exited_ok(r.status)) << r.log;
      continue;
    }
    ++kills;
    std::printf("kill %d after %.0f ms (%s): %.0f%% done before, %.0f%% after\n", kills, r.ms,
                in_startup ? "in the start-up" : ("at " + std::to_string(static_cast<int>(100 * target)) + "% + " +
                                                  std::to_string(static_cast<int>(jitter_ms)) + " ms").c_str(),
                100 * before, 100 * cmd.progress(out));
    const Snapshot now = snapshot(out, out.string());
    expect_whole_files(now, want, cmd, 1);
    if (!other_args_tried && cmd.partial(out)) {  // other arguments into this partial output
      other_args_tried = true;
      const ChildRun other = run_child(cmd.other_args(out), log);
      EXPECT_TRUE(WIFEXITED(other.status) && WEXITSTATUS(other.status) != 0) << "other arguments accepted:\n" << other.log;
      for (const std::string& w : cmd.refusal_words) EXPECT_NE(other.log.find(w), std::string::npos) << w << " in:\n" << other.log;
      // It may remove the killed run's temp file (its writer is gone); nothing else.
      EXPECT_EQ(differences(snapshot(out, out.string()), now), "") << "the refused run changed the partial output";
    }
    if (::testing::Test::HasFailure()) return;
  }
  const ChildRun last = run_child(cmd.args(out), log);
  ASSERT_TRUE(exited_ok(last.status)) << last.log;
  EXPECT_GE(kills, min_kills) << "the delays were too long to kill the run often";
  EXPECT_TRUE(other_args_tried) << "no kill left a partial output to rerun with other arguments";
  const Snapshot got = snapshot(out, out.string());
  EXPECT_EQ(temps_in(got), std::vector<std::string>{});
  EXPECT_EQ(got.size(), want.size());
  EXPECT_EQ(differences(got, want), "") << "differ from the uninterrupted run's";
  std::printf("%d kills in a row, then an uninterrupted rerun: %zu files equal the uninterrupted run's\n", kills,
              got.size());
}

int count_files(const fs::path& dir, const std::string& prefix, const std::string& ext) {
  int n = 0;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    n += name.rfind(prefix, 0) == 0 && e.path().extension() == ext && !is_temp(e.path());
  }
  return n;
}

// --- cache-oracle: 36 96x72 images, imgsz 448, one image a shard (36 shards,
// so a kill seldom falls in the last shard's write).
constexpr int kCacheImages = 36, kShardSize = 1, kShards = kCacheImages / kShardSize;

fs::path cache_dataset(const fs::path& dir) {
  fs::create_directories(dir / "images");
  for (int i = 0; i < kCacheImages; ++i) {
    cv::Mat img(72, 96, CV_8UC3, cv::Scalar(10 * i, 100, 200 - 5 * i));
    cv::rectangle(img, {i, 10}, {i + 30, 40}, cv::Scalar(20, 20, 230), -1);
    cv::imwrite((dir / "images" / ("im" + std::to_string(100 + i) + ".png")).string(), img);
  }
  std::ofstream(dir / "data.yaml") << "path: " << dir.string() << "\ntrain: images\nval: images\nnames:\n  0: a\n";
  return dir / "data.yaml";
}

std::vector<std::string> cache_args(const fs::path& yaml, const fs::path& out, const char* imgsz) {
  return {"cache-oracle", "--data", yaml.string(), "--oracle", "builtin", "--imgsz", imgsz, "--out", out.string(),
          "--shard-size", std::to_string(kShardSize), "--threads", "1"};
}

}  // namespace

TEST(KillRandom, CacheOracleKilledAtRandomInstantsEndsAsTheUninterruptedCache) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("kill_random_cache");
  const fs::path yaml = cache_dataset(dir / "data");
  Command cmd;
  cmd.args = [&](const fs::path& out) { return cache_args(yaml, out, "448"); };
  cmd.progress = [](const fs::path& out) { return count_files(out, "shard-", ".bin") / double(kShards); };
  cmd.bookkeeping = [](const std::string& rel) { return rel == "manifest.json"; };
  cmd.partial = [&](const fs::path& out) { return fs::exists(out / "manifest.json") && cmd.progress(out) < 1; };
  cmd.other_args = [&](const fs::path& out) { return cache_args(yaml, out, "224"); };
  cmd.refusal_words = {"was made with another configuration", "/imgsz -> 224", "--overwrite"};
  kill_in_a_row(cmd, dir, 10, 6);
}

namespace {

// --- data openimages: kOiImages JPEGs of the validation split (8 distinct
// 320x240 pictures, the rest hard links to them: a fast fixture), two boxes
// each (one a depiction, dropped), copied (--mode copy). Per image the import
// is a few system calls, so a run of seconds needs thousands of them.
constexpr int kOiImages = 5000, kOiPictures = 8;

std::string oi_id(int i) {
  char id[32];
  std::snprintf(id, sizeof id, "aaaa%012d", i);
  return id;
}

struct OiInputs {
  fs::path src, remap, other_remap;
};

OiInputs oi_tree(const fs::path& dir) {
  OiInputs in{dir / "oi", dir / "remap.csv", dir / "remap_other.csv"};
  fs::create_directories(in.src / "validation");
  std::ofstream(in.src / "oidv6-class-descriptions.csv") << "LabelName,DisplayName\n/m/mug,Mug\n/m/tb,Tennis ball\n";
  std::ofstream(in.remap) << "openimages_display_name,target_class,target_id\nMug,mug,0\nTennis ball,ball,1\n";
  std::ofstream(in.other_remap) << "openimages_display_name,target_class,target_id\nMug,mug,0\n";
  std::ofstream csv(in.src / "validation-annotations-bbox.csv");
  csv << "ImageID,Source,LabelName,Confidence,XMin,XMax,YMin,YMax,IsOccluded,IsTruncated,IsGroupOf,IsDepiction,IsInside\n";
  for (int i = 0; i < kOiImages; ++i) {
    const double x = (i % 50) / 100.0, y = (i % 37) / 100.0;
    csv << oi_id(i) << ",xclick," << (i % 3 ? "/m/mug" : "/m/tb") << ",1," << x << "," << x + 0.4 << "," << y << ","
        << y + 0.5 << ",0,0,0,0,0\n";
    csv << oi_id(i) << ",xclick,/m/tb,1,0.1,0.2,0.1,0.2,0,0,0,1,0\n";
    const fs::path jpg = in.src / "validation" / (oi_id(i) + ".jpg");
    if (i >= kOiPictures) {
      fs::create_hard_link(in.src / "validation" / (oi_id(i % kOiPictures) + ".jpg"), jpg);
      continue;
    }
    cv::Mat img(240, 320, CV_8UC3, cv::Scalar(30 * i, 90, 160));
    cv::circle(img, {40 + 20 * i, 120}, 30, cv::Scalar(20, 200, 20), -1);
    cv::imwrite(jpg.string(), img);
  }
  return in;
}

std::vector<std::string> oi_args(const OiInputs& in, const fs::path& remap, const fs::path& out) {
  return {"data", "openimages", "--src", in.src.string(), "--out", out.string(), "--remap", remap.string(),
          "--mode", "copy", "--quiet"};
}

}  // namespace

TEST(KillRandom, DataOpenImagesKilledAtRandomInstantsEndsAsTheUninterruptedImport) {
  const fs::path dir = auxft::testing::fresh_process_temp_dir("kill_random_openimages");
  const OiInputs in = oi_tree(dir);
  Command cmd;
  cmd.args = [&](const fs::path& out) { return oi_args(in, in.remap, out); };
  cmd.progress = [](const fs::path& out) { return count_files(out / "val" / "labels", "", ".txt") / double(kOiImages); };
  cmd.bookkeeping = [](const std::string& rel) { return rel == ".auxft-openimages.json"; };
  cmd.partial = [](const fs::path& out) { return fs::exists(out / ".auxft-openimages.json") && !fs::exists(out / "data.yaml"); };
  cmd.other_args = [&](const fs::path& out) { return oi_args(in, in.other_remap, out); };
  cmd.refusal_words = {"holds an import made from other inputs", "another remap table", "--replace"};
  kill_in_a_row(cmd, dir, 10, 6);
}
