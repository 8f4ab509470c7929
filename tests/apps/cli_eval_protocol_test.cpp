// `auxft eval fewshot` with the paper's protocol (issue 11 item 1), run as a
// child process on the synthetic POD set with two different untrained
// checkpoints (class biases zeroed so that they detect): BASE (no
// Translator) and DISTILLED (other weights, with a Translator).
//   - last, concat and the upper limit equal a --single-model run on BASE,
//     auxft equals a run on DISTILLED, and DISTILLED's own last row differs
//     (so a row taken from the wrong model would show);
//   - the --table-csv format and the model column; --r2-concat;
//   - the option errors (no --base-model, both modes, auxft or --r2-concat
//     from a model without a Translator, two learners with --table-csv,
//     different training sizes).
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "nn/safetensors.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "tests/apps/cli_run.h"
#include "tests/support/temp_dirs.h"

namespace {

namespace fs = std::filesystem;

using auxft::testing::CliRun;
using auxft::testing::run_cli;

std::string read_text(const fs::path& p) {
  std::ifstream in(p);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// A YOLOv8n with nc 31 (+ a 3x3 Translator) in the trainer's checkpoint layout.
fs::path write_model(const fs::path& path, uint64_t seed, bool translator, int imgsz = 64) {
  auxft::nn::YoloV8Options yo;
  yo.nc = 31;
  yo.seed = seed;
  auxft::nn::YoloV8 yolo(yo);
  auxft::nn::NamedTensors all = yolo.state_dict();
  for (auto& [k, t] : all)  // class scores near 0.5: plenty of detections
    if (k.find("model.22.cv3.") == 0 && k.find(".2.bias") != std::string::npos) t.fill_(0.0);
  std::map<std::string, std::string> meta{{"arch", "yolov8n"}, {"nc", "31"}, {"imgsz", std::to_string(imgsz)}};
  if (translator) {
    auxft::nn::TranslatorConfig tc;
    const auto ch = yolo.feature_channels();
    tc.in_channels = {ch[0], ch[1], ch[2]};
    auxft::Generator gen(seed + 1);
    auxft::nn::Translator tr(tc, &gen);
    for (auto& kv : tr.state_dict()) all.push_back(kv);
    meta["translator"] = "3x3";
    meta["resample"] = "reference";
  }
  auxft::nn::write_safetensors(path.string(), all, meta);
  return path;
}

struct World {
  fs::path dir, synth, base, distilled;
};

World make_world(const std::string& name, bool with_data) {
  World w;
  w.dir = auxft::testing::process_temp_dir("auxft_cli_protocol_" + name);
  w.base = write_model(w.dir / "base.safetensors", 3, false);
  w.distilled = write_model(w.dir / "distilled.safetensors", 17, true);
  w.synth = w.dir / "synth";
  if (with_data) {
    const CliRun r = run_cli({"data", "synth", "--out", w.synth.string(), "--quiet", "--threads", "2"}, w.dir);
    EXPECT_EQ(r.code, 0) << r.output;
  }
  return w;
}

std::vector<std::string> fewshot(const World& w, std::vector<std::string> extra, bool imgsz64 = true) {
  std::vector<std::string> a{"eval",      "fewshot", "--root", w.synth.string(), "--episodes",      "2",
                             "--quiet",   "--threads", "2",    "--query-gt-boxes"};
  if (imgsz64) a.insert(a.end(), {"--imgsz", "64"});
  a.insert(a.end(), extra.begin(), extra.end());
  return a;
}

// --table-csv lines keyed by "row,shots", value = gt_acc,acc,map50_95,map50 (model and seed cut out).
std::map<std::string, std::string> table_lines(const fs::path& csv, std::map<std::string, std::string>* models) {
  std::map<std::string, std::string> out;
  std::istringstream in(read_text(csv));
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "row,model,seed,shots,gt_acc,acc,map50_95,map50");
  while (std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
    if (line.back() == ',') f.push_back("");
    EXPECT_EQ(f.size(), 8u) << line;
    if (f.size() != 8) continue;
    const std::string key = f[0] + "," + f[3];
    out[key] = f[4] + "," + f[5] + "," + f[6] + "," + f[7];
    if (models) (*models)[key] = f[1] + "," + f[2];
  }
  return out;
}

TEST(CliEvalProtocol, EachRowComesFromItsOwnModel) {
  const World w = make_world("rows", true);
  const fs::path proto = w.dir / "proto.csv", on_base = w.dir / "base.csv", on_distilled = w.dir / "distilled.csv";
  CliRun r = run_cli(fewshot(w, {"--model", w.distilled.string(), "--base-model", w.base.string(), "--features",
                                 "last,concat,auxft", "--shots", "1,5", "--table-csv", proto.string(), "--seed-tag", "4"}),
                     w.dir);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("(the paper's protocol)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("rel. baseline (last)"), std::string::npos) << r.output;
  EXPECT_EQ(r.output.find("single-model mode"), std::string::npos) << r.output;
  r = run_cli(fewshot(w, {"--model", w.base.string(), "--single-model", "--features", "last,concat", "--shots", "1,5",
                          "--table-csv", on_base.string()}),
              w.dir);
  ASSERT_EQ(r.code, 0) << r.output;
  EXPECT_NE(r.output.find("single-model mode: every row from --model, not the paper's protocol"), std::string::npos)
      << r.output;
  r = run_cli(fewshot(w, {"--model", w.distilled.string(), "--single-model", "--features", "auxft,last", "--shots",
                          "1,5", "--table-csv", on_distilled.string()}),
              w.dir);
  ASSERT_EQ(r.code, 0) << r.output;

  std::map<std::string, std::string> models;
  const auto p = table_lines(proto, &models), b = table_lines(on_base, nullptr), d = table_lines(on_distilled, nullptr);
  ASSERT_EQ(p.size(), 8u);  // (last, concat, auxft, upper-limit) x (1, 5)
  for (const char* key : {"last,1", "last,5", "concat,1", "concat,5", "upper-limit,1", "upper-limit,5"}) {
    SCOPED_TRACE(key);
    EXPECT_EQ(models[key], "base,4");
    ASSERT_EQ(b.count(key), 1u);
    EXPECT_EQ(p.at(key), b.at(key));
  }
  for (const char* key : {"auxft,1", "auxft,5"}) {
    SCOPED_TRACE(key);
    EXPECT_EQ(models[key], "distilled,4");
    EXPECT_EQ(p.at(key), d.at(key));
  }
  EXPECT_NE(p.at("last,1"), d.at("last,1"));  // the other model's last row is another row
  EXPECT_NE(p.at("upper-limit,1"), d.at("upper-limit,1"));
  EXPECT_EQ(p.at("upper-limit,1"), p.at("upper-limit,5"));  // one number, written per shots
  EXPECT_EQ(p.at("upper-limit,1").substr(0, 1), ",");       // no gt_acc
  EXPECT_NE(p.at("auxft,1").substr(0, 1), ",");             // --query-gt-boxes: gt_acc
}

TEST(CliEvalProtocol, R2ConcatIsPrintedAndInTheCsv) {
  const World w = make_world("r2", true);
  const fs::path csv = w.dir / "r2.csv";
  const CliRun r = run_cli(fewshot(w, {"--model", w.distilled.string(), "--base-model", w.base.string(), "--features",
                                       "auxft,last", "--r2-concat", "--csv", csv.string()}),
                           w.dir);
  ASSERT_EQ(r.code, 0) << r.output;
  // Every GT box of the val_crop query folder, one line per box in the label files.
  int64_t boxes = 0;
  for (const auto& e : fs::directory_iterator(w.synth / "pod" / "val_crop" / "labels")) {
    std::istringstream in(read_text(e.path()));
    for (std::string line; std::getline(in, line);) boxes += line.empty() ? 0 : 1;
  }
  ASSERT_GT(boxes, 0);
  const std::string head = "R^2 of pooled R1 (384-d) fitted from pooled concat (448-d) of " + w.distilled.string() +
                           ", OLS with intercept on " + std::to_string(boxes) + " query GT boxes: in-sample ";
  const size_t at = r.output.find(head);
  ASSERT_NE(at, std::string::npos) << r.output;
  const double in_sample = std::stod(r.output.substr(at + head.size()));
  EXPECT_LE(in_sample, 1.0);
  EXPECT_GT(in_sample, 0.0);
  const std::string text = read_text(csv);
  EXPECT_NE(text.find(",r2_in,r2_heldout\n"), std::string::npos) << text;
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    if (line.rfind("auxft,distilled,", 0) == 0) {
      const std::string tail = line.substr(line.rfind(',', line.rfind(',') - 1) + 1);
      EXPECT_NEAR(std::stod(tail), in_sample, 1e-4) << line;  // r2_in (6 decimals vs 4 printed)
    }
    if (line.rfind("last,base,", 0) == 0) {
      EXPECT_EQ(line.substr(line.size() - 2), ",,") << line;  // only the auxft rows carry R^2
    }
  }
}

TEST(CliEvalProtocol, OptionErrorsNameTheProblem) {
  const World w = make_world("errors", false);
  const fs::path other = write_model(w.dir / "other.safetensors", 5, true, 96);
  auto expect_error = [&](const std::vector<std::string>& extra, const std::string& message, int code = 1,
                          bool imgsz64 = true) {
    const CliRun r = run_cli(fewshot(w, extra, imgsz64), w.dir);
    EXPECT_FALSE(r.signalled) << r.output;
    EXPECT_EQ(r.code, code) << r.output;
    EXPECT_NE(r.output.find(message), std::string::npos) << r.output;
  };
  expect_error({"--model", w.distilled.string(), "--features", "auxft,concat"},
               "--features concat: the paper's protocol takes last, concat and the oracle rows from the base detector "
               "(trained without distillation): pass --base-model BASE, or --single-model");
  expect_error({"--model", w.distilled.string(), "--single-model", "--base-model", w.base.string()},
               "--base-model excludes --single-model", 108);  // CLI::ExitCodes::ExcludesError
  expect_error({"--model", w.base.string(), "--single-model", "--features", "auxft,last"},
               "--features auxft: --model " + w.base.string() + " has no Translator");
  expect_error({"--model", w.base.string(), "--single-model", "--features", "last", "--r2-concat"},
               "--r2-concat: --model " + w.base.string() + " has no Translator");
  expect_error({"--model", w.distilled.string(), "--single-model", "--features", "last", "--learner",
                "conditional,simpleshot", "--table-csv", (w.dir / "t.csv").string()},
               "--table-csv has no learner column: give one --learner");
  expect_error({"--model", other.string(), "--base-model", w.base.string(), "--features", "last"},
               "--model " + other.string() + " was trained at imgsz 96, --base-model " + w.base.string() +
                   " at 64: pass --imgsz",
               1, false);
  expect_error({"--model", w.distilled.string(), "--features", "auxft,lats"}, "features 'lats': expected auxft");
}

}  // namespace
