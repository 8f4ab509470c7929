// Every numeric option of every command refuses 0 / -1 / huge / NaN / inf /
// non-numeric values at parse time (issue 15, apps/cli_limits.h): CLI11's
// ValidationError exit code 105, the option, the value and the rule in the
// message, never "bad_alloc", "terminate" or a signal. The commands get a
// dummy file for their required inputs: the check must come before any file
// is read.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "apps/cli_limits.h"
#include "tests/apps/cli_run.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;
using auxft::testing::run_cli;
using Args = std::vector<std::string>;

struct Limits {
  fs::path dir = auxft::testing::fresh_process_temp_dir("auxft_cli_limits");
  std::string f = (dir / "any.txt").string(), out = (dir / "out").string();
  Limits() { std::ofstream(f) << "x"; }
};

Limits& env() {
  static Limits l;
  return l;
}

// A command line that parses up to the option under test.
Args command(const std::string& name) {
  const std::string& f = env().f;
  const std::string& out = env().out;
  if (name == "detect") return {"detect", "--weights", f, "--source", f, "--out", out};
  if (name == "val") return {"val", "--model", f, "--data", f, "--out", out};
  if (name == "export") return {"export", "--weights", f, "--out", out + ".onnx"};
  if (name == "personalize detect") return {"personalize", "detect", "--model", f, "--store", f, "--source", f};
  if (name == "personalize enroll") return {"personalize", "enroll", "--model", f, "--store", f, "--image", f};
  if (name == "eval fewshot") return {"eval", "fewshot", "--model", f, "--root", out};
  if (name == "cache-oracle") return {"cache-oracle", "--data", f, "--out", out};
  if (name == "data perseg") return {"data", "perseg", "--src", out, "--out", out};
  if (name == "data core50") return {"data", "core50", "--src", out, "--out", out};
  if (name == "demo") return {"demo"};
  ADD_FAILURE() << name;
  return {};
}

struct IntOption {
  const char* command;
  const char* option;
  int64_t lo, hi;
};
struct RealOption {
  const char* command;
  const char* option;
  double lo, hi;
  const char* lo_text;
  const char* hi_text;
};

void expect_refused(const Args& args, const std::string& message) {
  SCOPED_TRACE(::testing::PrintToString(args));
  const auxft::testing::CliRun r = run_cli(args, env().dir);
  EXPECT_FALSE(r.signalled) << "killed by signal " << r.signal << "\n" << r.output;
  EXPECT_EQ(r.code, 105) << r.output;  // CLI::ExitCodes::ValidationError
  EXPECT_NE(r.output.find(message), std::string::npos) << "expected: " << message << "\n" << r.output;
  EXPECT_EQ(r.output.find("bad_alloc"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("terminate"), std::string::npos) << r.output;
}

Args with(const std::string& cmd, const std::string& option, const std::string& value) {
  Args a = command(cmd);
  a.push_back(option);
  a.push_back(value);
  return a;
}

TEST(CliLimits, EveryIntegerOptionRefusesOutOfRangeAndNonIntegers) {
  using auxft::apps::kMaxBatch;
  const std::vector<IntOption> options = {
      {"detect", "--imgsz", 32, 4096},           {"detect", "--max-det", 1, 100000},
      {"detect", "--line-width", 1, 1000},       {"detect", "--classes", 0, 9999},
      {"val", "--imgsz", 32, 4096},              {"val", "--batch", 1, kMaxBatch},
      {"export", "--imgsz", 32, 4096},           {"personalize detect", "--imgsz", 32, 4096},
      {"personalize detect", "--classes", 0, 9999}, {"personalize detect", "--line-width", 1, 1000},
      {"personalize enroll", "--imgsz", 32, 4096}, {"eval fewshot", "--imgsz", 32, 4096},
      {"eval fewshot", "--episodes", 1, 1000000}, {"eval fewshot", "--first-episode", 0, 1000000000},
      {"eval fewshot", "--val-mode", 0, 5},      {"cache-oracle", "--imgsz", 14, 2048},
      {"cache-oracle", "--batch", 1, kMaxBatch}, {"cache-oracle", "--shard-size", 1, 1000000},
      {"data perseg", "--episodes", 1, 1000000}, {"data perseg", "--shots", 1, 1000},
      {"data perseg", "--max-images", 0, 1000000}, {"data core50", "--frame-step", 1, 1000000},
      {"data core50", "--max-frames", 0, 1000000}, {"data core50", "--episodes", 1, 1000000},
      {"data core50", "--queries", 0, 1000000},  {"demo", "--steps", 1, 1000000},
      {"demo", "--size", 8, 1024},               {"demo", "--batch", 1, 256},
  };
  for (const IntOption& o : options) {
    const std::string rule = "must be between " + std::to_string(o.lo) + " and " + std::to_string(o.hi);
    const std::string opt = o.option;
    expect_refused(with(o.command, opt, std::to_string(o.lo - 1)),
                   opt + ": " + std::to_string(o.lo - 1) + " is out of range: " + rule);
    expect_refused(with(o.command, opt, std::to_string(o.hi + 1)),
                   opt + ": " + std::to_string(o.hi + 1) + " is out of range: " + rule);
    expect_refused(with(o.command, opt, "100000000000000000000"),
                   opt + ": 100000000000000000000 is out of range: " + rule);
    for (const char* bad : {"1e12", "nan", "inf", "abc", "2.5"})
      expect_refused(with(o.command, opt, bad), opt + ": '" + bad + "' is not an integer");
  }
}

TEST(CliLimits, EveryRealOptionRefusesOutOfRangeNanAndInf) {
  const std::vector<RealOption> options = {
      {"detect", "--conf", 0, 1, "0", "1"},
      {"detect", "--iou", 0, 1, "0", "1"},
      {"val", "--conf", 0, 1, "0", "1"},
      {"val", "--iou", 0, 1, "0", "1"},
      {"personalize detect", "--conf", 0, 1, "0", "1"},
      {"personalize detect", "--iou", 0, 1, "0", "1"},
      {"eval fewshot", "--expand-rate", 0.01, 100, "0.01", "100"},
      {"demo", "--lr", 0, 100, "0", "100"},
  };
  for (const RealOption& o : options) {
    const std::string opt = o.option;
    const std::string rule = std::string("must be between ") + o.lo_text + " and " + o.hi_text;
    expect_refused(with(o.command, opt, "-1"), opt + ": -1 is out of range: " + rule);
    expect_refused(with(o.command, opt, "1e12"), opt + ": 1e12 is out of range: " + rule);
    expect_refused(with(o.command, opt, "1e999"), opt + ": 1e999 is out of range: " + rule);
    expect_refused(with(o.command, opt, "nan"), opt + ": nan is not a finite number");
    expect_refused(with(o.command, opt, "inf"), opt + ": inf is not a finite number");
    expect_refused(with(o.command, opt, "high"), opt + ": 'high' is not a number");
  }
}

// `auxft train` (and finetune-head) bind the rows of train/train_options.def:
// each number option's row has a lower and an upper rule (issue 15), and the
// text is read strictly (CLI11 let "100000000000000000000" through as --batch,
// and "-1" wrap to a huge --seed).
struct TrainCase {
  const char* option;
  const char* value;
  const char* message;  // after "--option: "
};

TEST(CliLimits, EveryTrainNumberOptionIsBoundedAtParseTime) {
  const std::vector<TrainCase> cases = {
      {"imgsz", "31", "must be in [32, 4096], got 31"},
      {"imgsz", "100000000000000000000", "must be in [32, 4096], got 100000000000000000000"},
      {"epochs", "0", "must be >= 1, got 0"},
      {"epochs", "100001", "must be <= 100000, got 100001"},
      {"epochs", "1e12", "not an integer: 1e12"},
      {"batch", "0", "must be >= 1, got 0"},
      {"batch", "-1", "must be >= 1, got -1"},
      {"batch", "4097", "must be <= 4096, got 4097"},
      {"batch", "100000000000000000000", "must be <= 4096, got 100000000000000000000"},
      {"batch", "-100000000000000000000", "must be >= 1, got -100000000000000000000"},
      {"batch", "nan", "not an integer: nan"},
      {"batch", "2.5", "not an integer: 2.5"},
      {"workers", "-1", "-1 is out of range: must be between 0 and 256"},
      {"workers", "100000", "100000 is out of range: must be between 0 and 256"},
      {"warmup-iters", "-1", "must be >= 0, got -1"},
      {"warmup-iters", "1000000001", "must be <= 1000000000, got 1000000001"},
      {"max-batches", "1000000001", "must be <= 1000000000, got 1000000001"},
      {"val-period", "0", "must be >= 1, got 0"},
      {"val-period", "100001", "must be <= 100000, got 100001"},
      {"patience", "100001", "must be <= 100000, got 100001"},
      {"save-period", "-2", "must be >= -1, got -2"},
      {"save-period", "100001", "must be <= 100000, got 100001"},
      {"seed", "-1", "must be an integer in [0, 18446744073709551615], got -1"},
      {"seed", "18446744073709551616", "must be an integer in [0, 18446744073709551615], got 18446744073709551616"},
      {"seed", "abc", "must be an integer in [0, 18446744073709551615], got abc"},
      {"lr", "0", "must be > 0, got 0"},
      {"lr", "-1", "must be > 0, got -1"},
      {"lr", "10.5", "must be <= 10, got 10.5"},
      {"lr", "1e12", "must be <= 10, got 1e12"},
      {"lr", "nan", "not a finite number: nan"},
      {"lr", "inf", "not a finite number: inf"},
      {"lr", "high", "not a finite number: high"},
      {"weight-decay", "-1", "must be >= 0, got -1"},
      {"weight-decay", "2", "must be <= 1, got 2"},
      {"grad-clip", "1e12", "must be <= 100000, got 1e12"},
      {"val-iou", "1.5", "must be <= 1, got 1.5"},
      {"mosaic", "nan", "not a finite number: nan"},
      {"ddp-bucket-mb", "0", "must be > 0, got 0"},
      {"ddp-bucket-mb", "5000", "must be <= 4096, got 5000"},
  };
  for (const TrainCase& c : cases) {
    const std::string opt = std::string("--") + c.option;
    expect_refused({"train", "--data", env().f, opt, c.value}, opt + ": " + c.message);
  }
  // The ultralytics key=value form is rewritten into the options above (apps/kv_args.h).
  expect_refused({"train", "data=" + env().f, "batch=5000"}, "--batch: must be <= 4096, got 5000");
  // finetune-head binds the same rows.
  expect_refused({"finetune-head", "--data", env().f, "--weights", env().f, "--epochs", "100001"},
                 "--epochs: must be <= 100000, got 100001");
}

TEST(CliLimits, CommaListsNameTheBadItem) {
  expect_refused(with("data core50", "--shots", "1,0"), "--shots: '1,0': 0 is out of range: must be between 1 and 1000");
  expect_refused(with("data core50", "--shots", "1,x"), "--shots: '1,x': 'x' is not an integer");
  expect_refused(with("data core50", "--shots", "1,"), "--shots: '1,' has an empty item");
  // eval fewshot checks its --shots when it starts (its message format is older, tests/apps/cli_safety_test.cpp).
  const auxft::testing::CliRun r = run_cli(with("eval fewshot", "--shots", "1,5000"), env().dir);
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("--shots: '5000' is out of range: must be between 1 and 1000"), std::string::npos) << r.output;
}

// As ultralytics' check_imgsz: a size that is not a multiple of the largest
// stride is rounded up, with a warning, instead of failing deep in the model.
TEST(CliLimits, ImageSizeIsRoundedUpToAStrideMultipleWithAWarning) {
  EXPECT_EQ(auxft::apps::round_up_to_stride(200, 32), 224);
  EXPECT_EQ(auxft::apps::round_up_to_stride(224, 32), 224);
  EXPECT_EQ(auxft::apps::round_up_to_stride(33, 32), 64);
  CLI::App app;
  int imgsz = 0;
  app.add_option("--imgsz", imgsz)->transform(auxft::apps::StrideImageSize());
  app.parse(Args{"200", "--imgsz"});  // CLI11 parses a reversed vector
  EXPECT_EQ(imgsz, 224);
  app.parse(Args{"4096", "--imgsz"});
  EXPECT_EQ(imgsz, 4096);
  // On the command line: the warning, then the run goes on with 224 (and fails later on the dummy weights).
  const auxft::testing::CliRun r = run_cli(with("detect", "--imgsz", "200"), env().dir);
  EXPECT_NE(r.output.find("WARNING: --imgsz 200 is not a multiple of 32 (the largest stride): using 224"),
            std::string::npos)
      << r.output;
  EXPECT_NE(r.code, 105) << r.output;
}

TEST(CliLimits, ErrorTextsOfTheSharedChecks) {
  using auxft::apps::int_range_error;
  using auxft::apps::real_range_error;
  EXPECT_EQ(int_range_error("7", 1, 7), "");
  EXPECT_EQ(int_range_error("-9223372036854775808", INT64_MIN, 0), "");
  EXPECT_EQ(int_range_error("8", 1, 7), "8 is out of range: must be between 1 and 7");
  EXPECT_EQ(int_range_error("", 1, 7), "'' is not an integer");
  EXPECT_EQ(int_range_error(" 3", 1, 7), "' 3' is not an integer");
  EXPECT_EQ(real_range_error("0.25", 0, 1), "");
  EXPECT_EQ(real_range_error("1.0000001", 0, 1), "1.0000001 is out of range: must be between 0 and 1");
  EXPECT_EQ(real_range_error("-nan", 0, 1), "-nan is not a finite number");
}

}  // namespace
