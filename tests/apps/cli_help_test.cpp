// Issue 14 item 7: `auxft predict` is `auxft detect` (ultralytics' name), and
// --help shows flag names alone (no CLI11 "{false}" default-flag-value suffix).
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "tests/apps/cli_run.h"
#include "tests/support/temp_dirs.h"

namespace auxft::testing {
namespace {

TEST(CliHelp, PredictIsAnAliasOfDetect) {
  const auto dir = process_temp_dir("cli_help_predict");
  const CliRun detect = run_cli({"detect", "--help"}, dir);
  const CliRun predict = run_cli({"predict", "--help"}, dir);
  ASSERT_EQ(detect.code, 0) << detect.output;
  ASSERT_EQ(predict.code, 0) << predict.output;
  EXPECT_EQ(predict.output, detect.output);  // the same subcommand, its help names it "detect"
  EXPECT_NE(predict.output.find("--weights"), std::string::npos) << predict.output;
  // The root help lists the alias next to the name.
  const CliRun root = run_cli({"--help"}, dir);
  EXPECT_NE(root.output.find("detect, predict"), std::string::npos) << root.output;
  // And it runs detect: the same error for a missing model file.
  const CliRun bad = run_cli({"predict", "--weights", (dir / "none.safetensors").string(), "--source", dir.string()}, dir);
  const CliRun bad_detect =
      run_cli({"detect", "--weights", (dir / "none.safetensors").string(), "--source", dir.string()}, dir);
  EXPECT_NE(bad.code, 0);
  EXPECT_EQ(bad.output, bad_detect.output);
}

TEST(CliHelp, FlagsShowNoDefaultFlagValueInBraces) {
  const auto dir = process_temp_dir("cli_help_flags");
  const CliRun train = run_cli({"train", "--help"}, dir);
  ASSERT_EQ(train.code, 0) << train.output;
  EXPECT_NE(train.output.find("  --no-augment  "), std::string::npos) << train.output;
  for (const std::vector<std::string>& cmd :
       {std::vector<std::string>{"train", "--help"}, {"finetune-head", "--help"}, {"detect", "--help"},
        {"export", "--help"}, {"personalize", "detect", "--help"}, {"eval", "--help"}}) {
    const CliRun r = run_cli(cmd, dir);
    EXPECT_EQ(r.output.find("{false}"), std::string::npos) << cmd[0] << ":\n" << r.output;
    EXPECT_EQ(r.output.find("{true}"), std::string::npos) << cmd[0] << ":\n" << r.output;
  }
}

}  // namespace
}  // namespace auxft::testing
