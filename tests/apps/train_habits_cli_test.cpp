// Issue 14 item 3 through the CLI: key=value arguments, runs numbered under
// runs/<task>/<name>, no empty run dir after a failed start, --resume
// restoring args.yaml and refusing changed options, --patience,
// --save-period, the warm-up of a short run, shortest numbers in args.yaml,
// and the --imgsz rule at parse time.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "apps/kv_args.h"
#include "tests/apps/cli_run.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;
using auxft::testing::CliRun;
using auxft::testing::run_cli;

fs::path test_dir() { return auxft::testing::process_temp_dir("auxft_train_habits"); }

// Eight 64x64 images, one box each, classes 0 and 1.
std::string data_yaml() {
  static const std::string path = [] {
    const fs::path dir = test_dir() / "data";
    fs::create_directories(dir / "images");
    fs::create_directories(dir / "labels");
    for (int i = 0; i < 8; ++i) {
      cv::Mat img(64, 64, CV_8UC3, cv::Scalar(90 + 10 * i, 100, 110));
      const int x = 6 + 3 * i, s = 18 + 2 * (i % 4);
      cv::rectangle(img, cv::Point(x, 10 + i), cv::Point(x + s, 10 + i + s), cv::Scalar(220 - 20 * i, 40, 200), -1);
      cv::imwrite((dir / "images" / ("im" + std::to_string(i) + ".png")).string(), img);
      std::ofstream(dir / "labels" / ("im" + std::to_string(i) + ".txt"))
          << i % 2 << " " << (x + s / 2.0) / 64 << " " << (10 + i + s / 2.0) / 64 << " " << s / 64.0 << " "
          << s / 64.0 << "\n";
    }
    std::ofstream(dir / "data.yaml") << "path: " << dir.string() << "\ntrain: images\nval: images\nnames:\n  0: a\n  1: b\n";
    return (dir / "data.yaml").string();
  }();
  return path;
}

std::string read(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// A short run in key=value form: imgsz 64, no distillation, no loader
// threads; `extra` adds keys or replaces these (a key may be given once).
std::vector<std::string> short_run(const fs::path& project, const std::vector<std::string>& extra) {
  std::vector<std::string> a{"train"};
  auto key = [](const std::string& kv) { return kv.substr(0, kv.find('=')); };
  for (const std::string& kv : {"data=" + data_yaml(), std::string("imgsz=64"), std::string("batch=4"),
                                std::string("epochs=1"), std::string("distill=false"), std::string("workers=0"),
                                "project=" + project.string(), std::string("max_batches=1")})
    if (std::none_of(extra.begin(), extra.end(), [&](const std::string& e) { return key(e) == key(kv); })) a.push_back(kv);
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

bool has(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

TEST(KeyValueArgs, RewritesKeysOfTheChosenSubcommand) {
  CLI::App app;
  CLI::App* train = app.add_subcommand("train");
  std::string data, out;
  int epochs = 0;
  bool distill = true, flag = false;
  train->add_option("--data", data);
  train->add_option("--oracle-cache", out);
  train->add_option("--epochs", epochs);
  train->add_flag("--exist-ok", flag);
  train->add_flag_function("--no-distill", [&](std::int64_t) { distill = false; });
  const std::string existing = (test_dir() / "a=b.png").string();
  std::ofstream(existing) << "x";
  using V = std::vector<std::string>;
  EXPECT_EQ(auxft::apps::rewrite_key_value_args(app, {"train", "data=x.yaml", "epochs=3", "oracle_cache=c"}),
            (V{"train", "--data=x.yaml", "--epochs=3", "--oracle-cache=c"}));
  EXPECT_EQ(auxft::apps::rewrite_key_value_args(app, {"train", "distill=false", "exist_ok=true", "distill=True"}),
            (V{"train", "--no-distill", "--exist-ok=true"}));
  // An option's value, a file, a key before the subcommand and "--" stay as they are; unknown keys become options.
  EXPECT_EQ(auxft::apps::rewrite_key_value_args(app, {"train", "--data", "a=b.yaml", existing, "foo=1", "--", "x=1"}),
            (V{"train", "--data", "a=b.yaml", existing, "--foo=1", "--", "x=1"}));
  EXPECT_EQ(auxft::apps::rewrite_key_value_args(app, {"epochs=3", "train"}), (V{"--epochs=3", "train"}));
  V args = auxft::apps::rewrite_key_value_args(app, {"train", "data=x.yaml", "epochs=7", "distill=false"});
  std::reverse(args.begin(), args.end());
  app.parse(args);
  EXPECT_EQ(data, "x.yaml");
  EXPECT_EQ(epochs, 7);
  EXPECT_FALSE(distill);
}

TEST(TrainHabitsCli, UnknownKeyIsRefusedAsAnUnknownOption) {
  const CliRun r = run_cli({"train", "data=" + data_yaml(), "epoch=3"}, test_dir());
  EXPECT_NE(r.code, 0);
  EXPECT_TRUE(has(r.output, "The following argument was not expected: --epoch=3")) << r.output;
}

TEST(TrainHabitsCli, ImageSizeRuleAtParseTimeAndInHelp) {
  const fs::path project = test_dir() / "imgsz";
  CliRun r = run_cli({"train", "data=" + data_yaml(), "imgsz=200", "project=" + project.string()}, test_dir());
  EXPECT_EQ(r.code, 1);
  EXPECT_TRUE(has(r.output, "--imgsz 200: with an oracle the size must be a multiple of 32 and 14 (224, 448, 672)"))
      << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << "more than the error (a scan?):\n" << r.output;
  EXPECT_FALSE(fs::exists(project));
  r = run_cli({"train", "--help"}, test_dir());
  EXPECT_TRUE(has(r.output, "multiple of 32 and 14 (224, 448, 672")) << r.output;
  r = run_cli({"train", "data=" + data_yaml(), "batch=0"}, test_dir());
  EXPECT_TRUE(has(r.output, "--batch: must be >= 1, got 0")) << r.output;
}

TEST(TrainHabitsCli, RunsAreNumberedAndArgsYamlIsShortest) {
  const fs::path project = test_dir() / "numbered";
  CliRun r = run_cli(short_run(project, {"val_iou=0.7", "lr=0.003"}), test_dir());
  ASSERT_EQ(r.code, 0) << r.output;
  r = run_cli(short_run(project, {}), test_dir());
  ASSERT_EQ(r.code, 0) << r.output;
  r = run_cli(short_run(project, {"name=exp"}), test_dir());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(fs::exists(project / "train" / "weights" / "last.safetensors"));
  EXPECT_TRUE(fs::exists(project / "train2" / "weights" / "last.safetensors"));
  EXPECT_TRUE(fs::exists(project / "exp" / "weights" / "last.safetensors"));
  const std::string args = read(project / "train" / "args.yaml");
  EXPECT_TRUE(has(args, "\nval_iou: 0.7\n")) << args;
  EXPECT_TRUE(has(args, "\nlr0: 0.003\n")) << args;
  EXPECT_TRUE(has(args, "\nimgsz: 64\n")) << args;
  EXPECT_TRUE(has(args, "\ndistill: false\n")) << args;
  EXPECT_TRUE(has(args, "\nsave_dir: " + (project / "train").string() + "\n")) << args;
  EXPECT_TRUE(has(read(project / "train2" / "args.yaml"), "\nval_iou: 0.6\n"));
}

TEST(TrainHabitsCli, FailedStartLeavesNoRunDir) {
  const fs::path project = test_dir() / "failed";
  // 8 images, batch 16 and the reference's drop_last: no batch, found after the run dir is made.
  CliRun r = run_cli(short_run(project, {"batch=16"}), test_dir());
  EXPECT_EQ(r.code, 1);
  EXPECT_TRUE(has(r.output, "fewer than --batch 16")) << r.output;
  EXPECT_FALSE(fs::exists(project / "train")) << r.output;
  // A directory that was there before stays (--exist-ok reuses it).
  fs::create_directories(project / "mine");
  std::ofstream(project / "mine" / "notes.txt") << "keep";
  r = run_cli(short_run(project, {"batch=16", "name=mine", "exist_ok=true"}), test_dir());
  EXPECT_EQ(r.code, 1);
  EXPECT_TRUE(fs::exists(project / "mine" / "notes.txt"));
}

TEST(TrainHabitsCli, ResumeRestoresArgsAndRefusesChanges) {
  const fs::path project = test_dir() / "resume";
  CliRun r = run_cli(short_run(project, {}), test_dir());
  ASSERT_EQ(r.code, 0) << r.output;
  const fs::path run = project / "train";
  r = run_cli({"train", "--resume", (run / "weights" / "last.safetensors").string(), "epochs=4", "batch=2", "lr=0.5",
               "workers=1"},
              test_dir());
  EXPECT_EQ(r.code, 1);
  EXPECT_TRUE(has(r.output, "\n  --epochs: 1 -> 4\n  --batch: 4 -> 2\n  --lr: 0.001 -> 0.5\n")) << r.output;
  EXPECT_FALSE(has(r.output, "--workers:")) << r.output;
  // Nothing retyped: data, imgsz and the rest come from args.yaml, and the run is found from --project.
  r = run_cli({"train", "--resume", "--project", project.string(), "--workers", "1"}, test_dir());
  EXPECT_EQ(r.code, 1);
  EXPECT_TRUE(has(r.output, "training to 1 epochs is finished, nothing to resume")) << r.output;
}

TEST(TrainHabitsCli, PatienceStopsAndSavePeriodCopies) {
  const fs::path project = test_dir() / "patience";
  // lr ~0 and BN frozen: the fitness of epoch 1 is never beaten.
  const CliRun r = run_cli(short_run(project, {"epochs=5", "patience=2", "save_period=1", "lr=1e-12", "bn_eval=true"}),
                           test_dir());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(has(r.output, "stopping early after epoch 3: no better fitness in the last 2 epochs (best: epoch 1"))
      << r.output;
  const fs::path w = project / "train" / "weights";
  EXPECT_TRUE(fs::exists(w / "epoch1.safetensors"));
  EXPECT_TRUE(fs::exists(w / "epoch3.safetensors"));
  EXPECT_FALSE(fs::exists(w / "epoch4.safetensors"));
  std::istringstream csv(read(project / "train" / "results.csv"));
  int lines = 0;
  for (std::string line; std::getline(csv, line);) lines += !line.empty();
  EXPECT_EQ(lines, 1 + 3);  // header + epochs 1..3
}

// The short run: --epochs 3 --batch 8 with the default warm-up of 1000.
TEST(TrainHabitsCli, ShortRunWarmUpShrinksAndSaysSo) {
  const fs::path project = test_dir() / "warmup";
  const CliRun r = run_cli({"train", "--data", data_yaml(), "--imgsz", "64", "--epochs", "3", "--batch", "8",
                            "--no-distill", "--workers", "0", "--project", project.string()},
                           test_dir());
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_TRUE(has(r.output, "warm-up shortened to 1 iterations, a tenth of this run's 3")) << r.output;
  // lr/pg0 of epoch 2's step (k = 1, warm-up over): 1e-3 * 0.5 (1 + cos(pi / 3)) = 7.5e-4 (with 1000: 7.5e-7).
  std::istringstream csv(read(project / "train" / "results.csv"));
  std::string header, row;
  std::getline(csv, header);
  std::getline(csv, row);
  std::getline(csv, row);
  std::vector<std::string> names, values;
  for (std::istringstream h(header); std::getline(h, names.emplace_back(), ',');) {}
  for (std::istringstream v(row); std::getline(v, values.emplace_back(), ',');) {}
  const auto at = std::find_if(names.begin(), names.end(), [](const std::string& n) { return n.find("lr/pg0") != std::string::npos; });
  ASSERT_NE(at, names.end()) << header;
  EXPECT_NEAR(std::stod(values.at(static_cast<size_t>(at - names.begin()))), 7.5e-4, 1e-9) << row;
  EXPECT_TRUE(has(read(project / "train" / "args.yaml"), "\nwarmup_iters: 1\n"));
}

}  // namespace
