// `auxft convert` as a user runs it: on torch.save files of Debian's
// python3-torch (tests/nn/ref/torch_pickle_ref.py), the output equals what
// scripts/convert_ultralytics.py writes, and `auxft detect` gives the same
// raw output on both files; a malicious .pt is refused and never runs.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>

#include "nn/safetensors.h"
#include "tests/apps/cli_run.h"
#include "tests/support/data_test_util.h"
#include "tests/support/reference.h"

namespace auxft::apps {
namespace {

namespace fs = std::filesystem;
using auxft::testing::run_cli;

const fs::path& fixtures() {
  static const fs::path d = auxft::testing::reference_dir("tests/nn/ref/torch_pickle_ref.py", "yolo");
  return d;
}

TEST(ConvertCli, WritesThePythonConvertersFileAndDetectsTheSame) {
  const fs::path dir = data::testing::fresh_dir();
  const fs::path out = dir / "ckpt.safetensors", ref = fixtures() / "ckpt_ref.safetensors";
  const auto r = run_cli({"convert", (fixtures() / "ckpt.pt").string(), "-o", out.string()}, dir);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("yolov8n, nc=3, 355 tensors"), std::string::npos) << r.output;
  const nn::SafetensorsFile a = nn::read_safetensors(out.string()), b = nn::read_safetensors(ref.string());
  EXPECT_EQ(a.metadata, b.metadata);
  ASSERT_EQ(a.tensors.size(), b.tensors.size());
  for (size_t i = 0; i < a.tensors.size(); ++i) {
    ASSERT_EQ(a.tensors[i].first, b.tensors[i].first);
    ASSERT_EQ(a.tensors[i].second.to_vector(), b.tensors[i].second.to_vector()) << a.tensors[i].first;
  }
  data::testing::write_image(dir / "img.jpg", 96, 64);
  std::string raw[2];
  for (int k = 0; k < 2; ++k) {
    const fs::path npy = dir / (k ? "ref.npy" : "ours.npy");
    const auto d = run_cli({"detect", "--weights", (k ? ref : out).string(), "--source", (dir / "img.jpg").string(),
                            "--imgsz", "64", "--conf", "0.01", "--threads", "1", "--out",
                            (dir / (k ? "det_ref" : "det_ours")).string(), "--save-raw", npy.string()},
                           dir);
    ASSERT_EQ(d.code, 0) << d.output;
    raw[k] = data::testing::read_text(npy);
  }
  EXPECT_GT(raw[0].size(), 128u);
  EXPECT_EQ(raw[0], raw[1]);
}

TEST(ConvertCli, MaliciousCheckpointIsRefusedAndNothingRuns) {
  const fs::path dir = data::testing::fresh_dir();
  const fs::path out = dir / "evil.safetensors";
  const auto r = run_cli({"convert", (fixtures() / "evil.pt").string(), "-o", out.string()}, dir);
  EXPECT_FALSE(r.signalled);
  EXPECT_EQ(r.code, 1) << r.output;
  EXPECT_NE(r.output.find("evil.pt: evil/data.pkl: byte 17: GLOBAL: global 'posix.system' refused"), std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(out));
  EXPECT_FALSE(fs::exists(fixtures() / "PWNED"));
}

TEST(ConvertCli, ScaleFromTheCommandLineAndHelp) {
  const fs::path dir = data::testing::fresh_dir();
  const auto no_scale = run_cli({"convert", (fixtures() / "yolo_sd.pt").string(), "-o", (dir / "a.safetensors").string()}, dir);
  EXPECT_EQ(no_scale.code, 1);
  EXPECT_NE(no_scale.output.find("yolo_sd.pt: cannot tell the model scale: pass --scale n|s|m|l|x"), std::string::npos)
      << no_scale.output;
  const auto ok = run_cli({"convert", (fixtures() / "yolo_sd.pt").string(), "--scale", "n", "-o",
                           (dir / "a.safetensors").string()}, dir);
  ASSERT_EQ(ok.code, 0) << ok.output;
  EXPECT_EQ(nn::read_safetensors((dir / "a.safetensors").string()).metadata.at("auxft.model"), "yolov8n");
  const auto help = run_cli({"convert", "--help"}, dir);
  for (const char* o : {"--scale", "--kind", "-o,--out", "restricted unpickler"})
    EXPECT_NE(help.output.find(o), std::string::npos) << o;
}

}  // namespace
}  // namespace auxft::apps
