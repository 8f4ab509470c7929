// One model file everywhere (issue 14): load_detector tells files apart by
// content (an ONNX file named .safetensors still loads as ONNX), the ONNX
// backend (OpenCV DNN) reports the facts our writer put in metadata_props and
// the graph (nc, names, arch, imgsz, feature widths, R1) and gives the frozen
// runtime's outputs within 1e-4; wrong files and wrong sizes get one line
// saying what the file is; strict-load errors list 3 names unless verbose.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>

#include "core/autograd/grad_mode.h"
#include "core/ops/ops.h"
#include "core/random.h"
#include "export/detector_eager.h"
#include "export/detector_onnx.h"
#include "export/export_model.h"
#include "export/export_onnx.h"
#include "export/model_file.h"
#include "export/onnx_reader.h"
#include "nn/layers.h"
#include "nn/module.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "train/checkpoint.h"
#include "tests/support/error_message.h"
#include "tests/support/temp_dirs.h"
#include "tests/support/tensor_compare.h"

namespace auxft::exporting {
namespace {

namespace fs = std::filesystem;
using auxft::testing::error_message;
using auxft::testing::max_abs_diff;

struct Files {
  fs::path dir;
  std::string checkpoint, exported, onnx;
};

// A distilled yolov8n (nc 3, names a/b/c, imgsz 64) with BatchNorm statistics
// off the identity, saved as a training checkpoint, exported and written as
// ONNX at 64. Built once per process.
const Files& files() {
  static const Files f = [] {
    Files r;
    r.dir = auxft::testing::process_temp_dir("auxft_onnx_detector");
    nn::YoloV8Options yo;
    yo.nc = 3;
    yo.seed = 5;
    nn::YoloV8 yolo(yo);
    Generator g(21);
    // Running statistics of a random batch: the init's identity statistics
    // give maps that barely depend on the input.
    for (auto& [name, m] : yolo.named_modules())
      if (auto* bn = dynamic_cast<nn::BatchNorm2d*>(m)) bn->momentum = 1.0;
    {
      NoGradGuard ng;
      yolo.train();
      yolo.forward(Tensor::rand({2, 3, 64, 64}, g, 0.0, 1.0));
    }
    nn::NamedTensors state = yolo.state_dict();
    nn::TranslatorConfig tc;
    const auto ch = yolo.feature_channels();
    tc.in_channels = {ch[0], ch[1], ch[2]};
    nn::Translator tr(tc, &g);
    for (auto& kv : tr.state_dict()) state.push_back(kv);
    r.checkpoint = (r.dir / "model.safetensors").string();
    r.exported = (r.dir / "model.auxft.safetensors").string();
    r.onnx = (r.dir / "model.onnx").string();
    train::save_model_checkpoint(r.checkpoint, state,
                                 {{"format", "auxft-checkpoint-1"}, {"arch", "yolov8n"}, {"nc", "3"}, {"imgsz", "64"}, {"translator", "3x3"},
                                  {"resample", "reference"}, {"names", "a\nb\nc"}});
    export_safetensors(r.checkpoint, r.exported);
    export_onnx(r.checkpoint, r.onnx, 0);
    return r;
  }();
  return f;
}

std::string bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

TEST(OnnxReader, ReadsTheGraphsShapesAndTheCheckpointMetadata) {
  const OnnxFileInfo info = read_onnx_info(files().onnx);
  EXPECT_EQ(info.ir_version, 7);
  ASSERT_EQ(info.inputs.size(), 1u);  // initializers are not inputs
  EXPECT_EQ(info.inputs[0].name, "images");
  EXPECT_EQ(info.inputs[0].shape, (Shape{1, 3, 64, 64}));
  ASSERT_NE(info.output("output0"), nullptr);
  EXPECT_EQ(info.output("output0")->shape, (Shape{1, 7, 64 + 16 + 4}));
  EXPECT_EQ(info.output("r1")->shape, (Shape{1, 384, 4, 4}));
  EXPECT_EQ(info.output("p3")->shape, (Shape{1, 64, 8, 8}));
  EXPECT_EQ(info.output("p5")->shape, (Shape{1, 256, 2, 2}));
  EXPECT_EQ(info.metadata.at("arch"), "yolov8n");
  EXPECT_EQ(info.metadata.at("names"), "a\nb\nc");
  EXPECT_EQ(info.metadata.at("imgsz"), "64");
  EXPECT_EQ(info.metadata.at("strides"), "8,16,32");
  EXPECT_EQ(info.metadata.at("format"), "auxft-frozen-1");
}

TEST(ModelFile, TellsFilesApartByContent) {
  const fs::path dir = files().dir;
  EXPECT_EQ(sniff_model_file(files().checkpoint), ModelFileType::safetensors);
  EXPECT_EQ(sniff_model_file(files().onnx), ModelFileType::onnx);
  std::ofstream(dir / "fake.pt", std::ios::binary) << std::string("PK\3\4rest of a zip", 17);
  std::ofstream(dir / "notes.txt") << "hello, not a model\n";
  EXPECT_EQ(sniff_model_file((dir / "fake.pt").string()), ModelFileType::torch_zip);
  EXPECT_EQ(sniff_model_file((dir / "notes.txt").string()), ModelFileType::unknown);
  EXPECT_FALSE(looks_like_onnx(bytes_of(files().exported)));
  EXPECT_EQ(describe_model_file(files().checkpoint), "a training checkpoint");
  EXPECT_EQ(describe_model_file(files().exported), "an exported model (auxft-frozen-1)");
  EXPECT_EQ(describe_model_file(files().onnx), "an ONNX model");
  // An ONNX file under a safetensors name loads as ONNX.
  const fs::path renamed = dir / "really_onnx.safetensors";
  fs::copy_file(files().onnx, renamed, fs::copy_options::overwrite_existing);
  EXPECT_NE(dynamic_cast<OnnxDetector*>(load_detector(renamed.string()).get()), nullptr);
  const std::string pt = error_message([&] { load_detector((dir / "fake.pt").string()); });
  EXPECT_NE(pt.find("fake.pt: a PyTorch zip (.pt/.pth)"), std::string::npos) << pt;
  EXPECT_NE(pt.find("auxft convert"), std::string::npos) << pt;
  const std::string txt = error_message([&] { load_detector((dir / "notes.txt").string()); });
  EXPECT_NE(txt.find("notes.txt: not a model file (neither safetensors nor ONNX)"), std::string::npos) << txt;
  for (const std::string& m : {pt, txt}) EXPECT_EQ(m.find('\n'), std::string::npos) << m;
}

TEST(OnnxDetector, ReportsTheFilesFactsAndMatchesTheFrozenRuntime) {
  const auto onnx = load_detector(files().onnx), frozen = load_detector(files().exported);
  ASSERT_NE(dynamic_cast<OnnxDetector*>(onnx.get()), nullptr);
  EXPECT_EQ(onnx->arch(), "yolov8n");
  EXPECT_EQ(onnx->nc(), 3);
  EXPECT_EQ(onnx->names(), (std::vector<std::string>{"a", "b", "c"}));
  EXPECT_EQ(onnx->imgsz(), 64);
  EXPECT_TRUE(onnx->info().fixed_input);
  EXPECT_EQ(onnx->feature_channels(), frozen->feature_channels());
  EXPECT_EQ(onnx->r1_channels(), 384);
  EXPECT_EQ(onnx->grid(64), (std::array<int64_t, 2>{4, 4}));
  EXPECT_EQ(onnx->info().translator_variant, "3x3");
  // The same convolution weights: the frozen file's parameter counts.
  EXPECT_EQ(onnx->num_parameters(true), frozen->num_parameters(true));
  EXPECT_EQ(onnx->num_parameters(false), frozen->num_parameters(false));
  Generator g(4);
  const Tensor x = Tensor::rand({1, 3, 64, 64}, g, 0.0, 1.0);
  const DetectorOutput a = onnx->forward(x, true), b = frozen->forward(x, true);
  EXPECT_EQ(a.y.shape(), b.y.shape());
  // Within 1e-4 of each output's scale (export_onnx.h), scores apart from boxes.
  EXPECT_TRUE(output_diff(narrow(a.y, 1, 0, 4), narrow(b.y, 1, 0, 4)).ok());
  const OutputDiff scores = output_diff(narrow(a.y, 1, 4, 3), narrow(b.y, 1, 4, 3));
  EXPECT_TRUE(scores.ok()) << scores.max;
  EXPECT_EQ(scores.bound, 1e-4);
  ASSERT_EQ(a.feats.size(), 3u);
  for (int l = 0; l < 3; ++l) EXPECT_TRUE(output_diff(a.feats[l], b.feats[l]).ok()) << "P" << l + 3;
  ASSERT_TRUE(a.r1.defined());
  EXPECT_TRUE(output_diff(a.r1, b.r1).ok());
  EXPECT_GT(max_abs_diff(a.feats[0], onnx->forward(Tensor::zeros({1, 3, 64, 64}), false).feats[0]), 1e-3);
  EXPECT_FALSE(onnx->forward(x, false).r1.defined());
  // The check export --check runs agrees, within its bound.
  const OnnxCheck c = check_onnx(files().onnx, *frozen, 64);
  EXPECT_TRUE(c.ok()) << c.boxes.max << " " << c.scores.max << " " << c.r1.max << " " << c.feats.max;
  EXPECT_GE(c.r1.max, 0.0);
  EXPECT_GE(c.feats.max, 0.0);
  // Against another model (other weights) the check fails.
  EagerDetector other(std::make_shared<nn::YoloV8>(nn::YoloV8Options{'n', 3, 99, true}));
  EXPECT_FALSE(check_onnx(files().onnx, other, 64).ok());
}

TEST(OnnxDetector, RefusesAnotherInputSizeInOneLine) {
  const auto onnx = load_detector(files().onnx);
  const std::string m = error_message([&] { onnx->forward(Tensor::zeros({1, 3, 96, 96}), false); });
  EXPECT_NE(m.find("model.onnx: an ONNX model of fixed input [1, 3, 64, 64], got [1, 3, 96, 96]"), std::string::npos) << m;
  EXPECT_EQ(m.find('\n'), std::string::npos) << m;
}

TEST(OnnxExport, RefusesAnOnnxSourceAndSaysWhatTheFileIs) {
  const std::string m = error_message([&] { export_onnx(files().onnx, (files().dir / "again.onnx").string(), 0); });
  EXPECT_NE(m.find("model.onnx: an ONNX model, but --weights expects a training checkpoint"), std::string::npos) << m;
  EXPECT_FALSE(fs::exists(files().dir / "again.onnx"));
}

TEST(OnnxExport, AnExplicitSizeIsTheGraphsAndItsMetadata) {
  const std::string out = (files().dir / "model96.onnx").string();
  const OnnxExportSummary s = export_onnx(files().checkpoint, out, 96);
  EXPECT_EQ(s.anchors, 144 + 36 + 9);
  EXPECT_EQ(load_detector(out)->imgsz(), 96);
  EXPECT_EQ(read_onnx_info(out).metadata.at("imgsz"), "96");
}

TEST(Detector, RequireSaysWhatTheFileIsAndWhatWasNeeded) {
  auto yolo = std::make_shared<nn::YoloV8>(nn::YoloV8Options{'n', 2, 0, true});
  const std::string weights = (files().dir / "plain.safetensors").string();
  train::save_model_checkpoint(weights, yolo->state_dict(), {{"arch", "yolov8n"}, {"nc", "2"}});
  const auto plain = load_detector(weights);
  const std::string m = error_message([&] { plain->require_translator("personalize"); });
  EXPECT_NE(m.find(weights + ": plain YOLOv8 weights lack the Translator (R1) needed by personalize"), std::string::npos)
      << m;
  EXPECT_NO_THROW(load_detector(files().onnx)->require_features("personalize"));
  EXPECT_NO_THROW(load_detector(files().onnx)->require_translator("personalize"));
}

// load_state_dict's strict error: the first 3 names of a kind and a count,
// every name when verbose.
TEST(LoadErrors, ListThreeNamesUnlessVerbose) {
  nn::YoloV8 m({'n', 2, 1, true});
  nn::NamedTensors sd = m.state_dict();
  sd.resize(sd.size() - 10);  // the last 10 entries missing
  auto message = [&] { return error_message([&] { nn::YoloV8({'n', 2, 1, true}).load_state_dict(sd, nn::LoadMode::strict, "f"); }); };
  const std::string brief = message();
  EXPECT_NE(brief.find("10 missing"), std::string::npos) << brief;
  EXPECT_EQ(std::count(brief.begin(), brief.end(), '\n'), 4) << brief;  // 3 names + "... and 7 more"
  EXPECT_NE(brief.find("... and 7 more missing (--verbose lists all)"), std::string::npos) << brief;
  nn::set_verbose_load_errors(true);
  const std::string full = message();
  nn::set_verbose_load_errors(false);
  EXPECT_EQ(std::count(full.begin(), full.end(), '\n'), 10) << full;
}

}  // namespace
}  // namespace auxft::exporting
