// `auxft export` (and the loaders detect / personalize share with it) against
// checkpoints whose tensors or metadata lie: every bad file is refused with an
// error naming the file and the tensor or key, before anything is sized from
// it, instead of folding out-of-bounds reads, dividing by zero or allocating
// what a metadata string asks for. Also: the export never replaces the
// checkpoint it reads, nor another training checkpoint unless forced.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>

#include "core/random.h"
#include "export/export_model.h"
#include "export/fold_bn.h"
#include "nn/safetensors.h"
#include "util/sha256.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"
#include "export/detector.h"
#include "tests/support/error_message.h"
#include "tests/support/temp_dirs.h"

namespace auxft::exporting {
namespace {

namespace fs = std::filesystem;

// A valid yolov8n (nc 3) + 3x3 Translator state dict and the metadata the
// trainer writes (train/trainer.cpp model_metadata).
struct Checkpoint {
  nn::NamedTensors tensors;
  Metadata metadata;
};

const Checkpoint& valid_checkpoint() {
  static const Checkpoint c = [] {
    Checkpoint k;
    nn::YoloV8Options yo;
    yo.nc = 3;
    yo.seed = 5;
    nn::YoloV8 yolo(yo);
    Generator g(9);
    nn::TranslatorConfig tc;
    const auto ch = yolo.feature_channels();
    tc.in_channels = {ch[0], ch[1], ch[2]};
    nn::Translator tr(tc, &g);
    k.tensors = yolo.state_dict();
    for (auto& kv : tr.state_dict()) k.tensors.push_back(kv);
    k.metadata = {{"format", "auxft-checkpoint-1"}, {"arch", "yolov8n"},  {"nc", "3"},
                  {"auxft.model", "yolov8n"},        {"auxft.nc", "3"},    {"names", "a\nb\nc"},
                  {"imgsz", "64"},                   {"strides", "8,16,32"}, {"translator", "3x3"},
                  {"resample", "reference"}};
    return k;
  }();
  return c;
}

// One folder per test process, removed when it exits (each test writes ~18 MB checkpoints).
std::string temp_file(const std::string& name) {
  static const fs::path dir = [] {
    const fs::path d = fs::path(::testing::TempDir()) / ("export_validation_" + std::to_string(::getpid()));
    fs::create_directories(d);
    auxft::testing::remove_at_exit(d);
    return d;
  }();
  return (dir / name).string();
}

// Writes the valid checkpoint with one tensor replaced (or none) and the
// metadata edited.
std::string write_checkpoint(const std::string& name, const std::string& tensor = "", const Shape& shape = {},
                             const std::function<void(Metadata&)>& edit_meta = {}) {
  Checkpoint c = valid_checkpoint();
  bool replaced = tensor.empty();
  for (auto& [k, t] : c.tensors)
    if (k == tensor) {
      t = Tensor::full(shape, 0.5);
      replaced = true;
    }
  EXPECT_TRUE(replaced) << tensor;
  if (edit_meta) edit_meta(c.metadata);
  const std::string path = temp_file(name);
  nn::write_safetensors(path, c.tensors, c.metadata);
  return path;
}

void expect_export_refused(const std::string& ckpt, const std::vector<std::string>& needles) {
  const std::string out = ckpt + ".out";
  fs::remove(out);
  const std::string what = auxft::testing::error_message<std::runtime_error>([&] { export_safetensors(ckpt, out); });
  ASSERT_FALSE(what.empty()) << ckpt << ": exported without an error";
  EXPECT_NE(what.find(ckpt), std::string::npos) << what;
  for (const auto& n : needles) EXPECT_NE(what.find(n), std::string::npos) << "'" << n << "' not in: " << what;
  EXPECT_FALSE(fs::exists(out)) << "a refused export left " << out;
  // The ONNX path folds the same way.
  EXPECT_THROW(fold_checkpoint(ckpt), std::runtime_error);
}

TEST(ExportValidation, ValidCheckpointExports) {
  const std::string ckpt = write_checkpoint("valid.safetensors"), out = temp_file("valid.auxft.safetensors");
  const ExportSummary s = export_safetensors(ckpt, out);
  EXPECT_EQ(s.folded, 57);
  EXPECT_EQ(s.metadata.at("nc"), "3");
  EXPECT_EQ(load_frozen(out).model.graph().nc, 3);
}

TEST(ExportValidation, OneElementBatchNormTensorIsRefusedNamingIt) {
  expect_export_refused(write_checkpoint("bn1.safetensors", "model.0.bn.running_var", {1}),
                        {"model.0.bn.running_var", "expected [16]", "found [1]"});
}

TEST(ExportValidation, EmptyConvWeightIsRefusedWithoutDividingByZero) {
  expect_export_refused(write_checkpoint("conv0.safetensors", "model.0.conv.weight", {0, 3, 3, 3}),
                        {"model.0.conv.weight", "[0, 3, 3, 3]"});
}

TEST(ExportValidation, MismatchedConvShapeIsRefused) {
  // Input channels 8 instead of 16: the graph would not connect (OpenCV cannot load such an ONNX file).
  expect_export_refused(write_checkpoint("inch.safetensors", "model.2.cv1.conv.weight", {32, 8, 1, 1}),
                        {"model.2.cv1.conv.weight", "expected [32, 32, 1, 1]", "found [32, 8, 1, 1]"});
}

TEST(ExportValidation, MismatchedTranslatorShapeIsRefused) {
  expect_export_refused(write_checkpoint("fmap.safetensors", "fmap1.weight", {384, 64, 1, 1}),
                        {"fmap1.weight", "found [384, 64, 1, 1]"});
}

TEST(ExportValidation, HugeClassCountIsRefusedBeforeAllocating) {
  for (const char* key : {"nc", "auxft.nc"}) {
    const std::string ckpt =
        write_checkpoint(std::string("nc_") + key + ".safetensors", "", {}, [&](Metadata& m) { m[key] = "1000000000000"; });
    expect_export_refused(ckpt, {key, "1000000000000"});
    const std::string what = auxft::testing::error_message<std::runtime_error>([&] { load_detector(ckpt); });  // was std::bad_alloc
    EXPECT_NE(what.find(key), std::string::npos) << what;
  }
}

TEST(ExportValidation, DetectLoaderRefusesHugeClassCountAndNameIndex) {
  // The plain weights loader nn::load_yolov8 (was std::bad_alloc for both).
  const std::string nc = write_checkpoint("detect_nc.safetensors", "", {}, [](Metadata& m) { m["auxft.nc"] = "1000000000000"; });
  const std::string nc_error = auxft::testing::error_message<std::runtime_error>([&] { nn::load_yolov8(nc); });
  EXPECT_NE(nc_error.find(nc), std::string::npos) << nc_error;
  EXPECT_NE(nc_error.find("auxft.nc"), std::string::npos) << nc_error;
  const std::string names = write_checkpoint("detect_names.safetensors", "", {},
                                             [](Metadata& m) { m["auxft.names"] = R"({"0": "a", "99999999999": "b"})"; });
  const std::string names_error = auxft::testing::error_message<std::runtime_error>([&] { nn::load_yolov8(names); });
  EXPECT_NE(names_error.find(names), std::string::npos) << names_error;
  EXPECT_NE(names_error.find("99999999999"), std::string::npos) << names_error;
}

TEST(ExportValidation, ClassCountDisagreeingWithTheTensorsIsRefused) {
  expect_export_refused(write_checkpoint("nc5.safetensors", "", {},
                                         [](Metadata& m) {
                                           m["nc"] = m["auxft.nc"] = "5";
                                           m["names"] = "a\nb\nc\nd\ne";
                                         }),
                        {"nc", "model.22.cv3.0.2.bias"});
}

TEST(ExportValidation, MoreNamesThanClassesAreRefused) {
  // (Fewer names than nc are allowed: the loaders fill in class<i>.)
  expect_export_refused(write_checkpoint("names4.safetensors", "", {}, [](Metadata& m) { m["names"] = "a\nb\nc\nd"; }),
                        {"names", "4 names", "nc is 3"});
}

TEST(ExportValidation, HugeJsonNameIndexIsRefused) {
  const std::string ckpt = write_checkpoint("names_json.safetensors", "", {}, [](Metadata& m) {
    m.erase("names");
    m["auxft.names"] = R"({"0": "a", "99999999999": "b"})";
  });
  expect_export_refused(ckpt, {"auxft.names", "99999999999"});
  const std::string what = auxft::testing::error_message<std::runtime_error>([&] { load_detector(ckpt); });  // was std::bad_alloc
  EXPECT_NE(what.find("auxft.names"), std::string::npos) << what;
}

TEST(ExportValidation, ImageSizeMustBeAPositiveMultipleOf32) {
  for (const char* bad : {"0", "-64", "33", "64x", "1000000000000"})
    expect_export_refused(write_checkpoint("imgsz.safetensors", "", {}, [&](Metadata& m) { m["imgsz"] = bad; }),
                          {"imgsz", bad});
}

TEST(ExportValidation, FrozenFileWithMismatchedShapeIsRefused) {
  const std::string ckpt = write_checkpoint("for_frozen.safetensors"), out = temp_file("frozen.auxft.safetensors");
  export_safetensors(ckpt, out);
  nn::SafetensorsFile f = nn::read_safetensors(out);
  for (auto& [k, t] : f.tensors)
    if (k == "model.22.cv3.1.2.bias") t = Tensor::zeros({2});
  const std::string bad = temp_file("frozen_bad.auxft.safetensors");
  nn::write_safetensors(bad, f.tensors, f.metadata);
  const std::string what = auxft::testing::error_message<std::runtime_error>([&] { load_frozen(bad); });
  EXPECT_NE(what.find(bad), std::string::npos) << what;
  EXPECT_NE(what.find("model.22.cv3.1.2.bias"), std::string::npos) << what;
  EXPECT_NE(what.find("found [2]"), std::string::npos) << what;
}

TEST(ExportValidation, FoldBatchNormChecksItsInputs) {
  const auto one = [](double v, Shape s) { return Tensor::full(s, v); };
  // A BatchNorm shorter than the conv's output channels (was read out of bounds).
  const std::string short_bn = auxft::testing::error_message<std::runtime_error>([&] {
    fold_batchnorm({{"p.conv.weight", one(1, {2, 1, 1, 1})}, {"p.bn.weight", one(1, {1})}, {"p.bn.bias", one(0, {2})},
                    {"p.bn.running_mean", one(0, {2})}, {"p.bn.running_var", one(1, {2})}});
  });
  EXPECT_NE(short_bn.find("p.bn.weight"), std::string::npos) << short_bn;
  EXPECT_NE(short_bn.find("[1]"), std::string::npos) << short_bn;
  // No output channels (was a division by zero).
  const std::string empty = auxft::testing::error_message<std::runtime_error>([&] {
    fold_batchnorm({{"p.conv.weight", one(1, {0, 1, 1, 1})}, {"p.bn.weight", one(1, {0})}, {"p.bn.bias", one(0, {0})},
                    {"p.bn.running_mean", one(0, {0})}, {"p.bn.running_var", one(1, {0})}});
  });
  EXPECT_NE(empty.find("p.conv.weight"), std::string::npos) << empty;
  // A 1-d "conv weight".
  const std::string flat = auxft::testing::error_message<std::runtime_error>([&] {
    fold_batchnorm({{"p.conv.weight", one(1, {2})}, {"p.bn.weight", one(1, {2})}, {"p.bn.bias", one(0, {2})},
                    {"p.bn.running_mean", one(0, {2})}, {"p.bn.running_var", one(1, {2})}});
  });
  EXPECT_NE(flat.find("p.conv.weight"), std::string::npos) << flat;
}

std::string sha(const std::string& p) { return util::sha256_file(p); }

TEST(ExportValidation, OutputEqualToTheWeightsIsRefused) {
  const std::string ckpt = write_checkpoint("same.safetensors");
  const std::string before = sha(ckpt);
  const fs::path p(ckpt);
  const std::string dotted = (p.parent_path() / "." / p.filename()).string();
  const std::string link = temp_file("same_hardlink.safetensors");
  fs::remove(link);
  fs::create_hard_link(ckpt, link);
  for (const std::string& out : {ckpt, dotted, link}) {
    for (bool force : {false, true}) {
      const std::string what = auxft::testing::error_message<std::runtime_error>([&] { export_safetensors(ckpt, out, force); });
      EXPECT_NE(what.find("same file"), std::string::npos) << out << ": " << what;
    }
  }
  EXPECT_EQ(sha(ckpt), before) << "the training checkpoint was replaced";
  EXPECT_EQ(valid_checkpoint().metadata.at("format"), nn::read_safetensors(ckpt).metadata.at("format"));
}

TEST(ExportValidation, OverwritingAnotherCheckpointNeedsForce) {
  const std::string ckpt = write_checkpoint("src.safetensors"), other = write_checkpoint("other_ckpt.safetensors");
  const std::string before = sha(other);
  const std::string what = auxft::testing::error_message<std::runtime_error>([&] { export_safetensors(ckpt, other); });
  EXPECT_NE(what.find(other), std::string::npos) << what;
  EXPECT_NE(what.find("--force"), std::string::npos) << what;
  EXPECT_EQ(sha(other), before);
  export_safetensors(ckpt, other, true);
  EXPECT_EQ(nn::read_safetensors(other).metadata.at("format"), "auxft-frozen-1");
  // An earlier export is replaced without asking (re-exporting is the normal workflow).
  const std::string again = temp_file("again.auxft.safetensors");
  export_safetensors(ckpt, again);
  EXPECT_NO_THROW(export_safetensors(ckpt, again));
}

}  // namespace
}  // namespace auxft::exporting
