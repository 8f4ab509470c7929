// The one checkpoint schema (nn/checkpoint.h) against files in the layouts
// the writers before it produced (git 7bd695b: train/run_checkpoints.cpp
// model_metadata and make_state, nn/yolo/yolov8_io.cpp yolov8_metadata,
// export/export_model.cpp fold_checkpoint), built here by hand key for key:
// each loads into the typed fields, and today's writers write the same keys.
// Also: an unknown format or version and a missing or malformed field are
// refused with an error naming the file, the key and the value.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <functional>

#include "core/random.h"
#include "nn/checkpoint.h"
#include "nn/safetensors.h"
#include "nn/translator.h"
#include "nn/yolo/yolov8.h"
#include "nn/yolo/yolov8_io.h"
#include "tests/support/error_message.h"
#include "tests/support/temp_dirs.h"

namespace auxft::nn {
namespace {

namespace fs = std::filesystem;

std::string temp_file(const std::string& name) {
  static const fs::path dir = [] {
    const fs::path d = fs::path(::testing::TempDir()) / ("checkpoint_schema_" + std::to_string(::getpid()));
    fs::create_directories(d);
    auxft::testing::remove_at_exit(d);
    return d;
  }();
  return (dir / name).string();
}

// yolov8n with 3 classes, a 3x3 Translator and one ColMap tensor, as `auxft train --colmap` holds them.
NamedTensors trained_tensors(bool with_translator = true) {
  YoloV8Options yo;
  yo.nc = 3;
  yo.seed = 1;
  YoloV8 yolo(yo);
  NamedTensors all = yolo.state_dict();
  if (with_translator) {
    TranslatorConfig tc;
    const auto ch = yolo.feature_channels();
    tc.in_channels = {ch[0], ch[1], ch[2]};
    Generator g(2);
    for (auto& kv : Translator(tc, &g).state_dict()) all.push_back(kv);
    all.emplace_back("colmap.fmap.weight", Tensor::zeros({3, 384, 1, 1}));
  }
  return all;
}

// HEAD's Run::model_metadata: yolov8_metadata(yolo, names, "auxft train <data>") + the trainer's keys.
MetadataMap old_trainer_metadata() {
  return {{"auxft.model", "yolov8n"},
          {"auxft.nc", "3"},
          {"auxft.names", R"(["person","car","dog"])"},
          {"auxft.source", "auxft train data/pod.yaml"},
          {"format", "auxft-checkpoint-1"},
          {"names", "person\ncar\ndog"},
          {"imgsz", "224"},
          {"strides", "8,16,32"},
          {"translator", "3x3"},
          {"resample", "paper"},
          {"oracle_cache", "cache/pod"},
          {"epoch", "7"}};
}

std::string write(const std::string& name, const NamedTensors& tensors, const MetadataMap& meta) {
  const std::string path = temp_file(name);
  write_safetensors(path, tensors, meta);
  return path;
}

TEST(CheckpointSchema, TrainingCheckpointOfTheOldWriterLoads) {
  const NamedTensors tensors = trained_tensors();
  const std::string path = write("old_last.safetensors", tensors, old_trainer_metadata());
  const Checkpoint c = Checkpoint::load(path);
  EXPECT_EQ(c.meta.kind, CheckpointKind::trained);
  EXPECT_EQ(c.meta.version, 1);
  EXPECT_EQ(c.meta.scale, 'n');
  EXPECT_EQ(c.meta.nc, 3);
  EXPECT_EQ(c.meta.names, (std::vector<std::string>{"person", "car", "dog"}));
  EXPECT_EQ(c.meta.imgsz, 224);
  EXPECT_EQ(c.meta.translator, "3x3");
  EXPECT_EQ(c.meta.resample, ResampleRule::paper);
  EXPECT_EQ(c.meta.oracle.cache, "cache/pod");
  EXPECT_EQ(c.meta.source, "auxft train data/pod.yaml");
  EXPECT_EQ(c.meta.epoch, 7);
  EXPECT_EQ(c.tensors.size(), tensors.size());
  const NamedTensors colmap = c.colmap_tensors();
  ASSERT_EQ(colmap.size(), 1u);
  EXPECT_EQ(colmap[0].first, "fmap.weight");
  EXPECT_EQ(c.detector_tensors().size() + c.translator_tensors().size() + 1, tensors.size());
  // Today's writer writes the old layout, key for key.
  EXPECT_EQ(c.meta.to_map(), old_trainer_metadata());
}

TEST(CheckpointSchema, PlainWeightsOfTheOldWriterLoad) {
  // HEAD's yolov8_metadata: no "format".
  const MetadataMap old = {{"auxft.model", "yolov8n"}, {"auxft.nc", "3"}, {"auxft.names", R"({"0": "a", "2": "c"})"},
                           {"auxft.source", "ultralytics yolov8n.pt"}};
  const Checkpoint c = Checkpoint::load(write("old_weights.safetensors", trained_tensors(false), old));
  EXPECT_EQ(c.meta.kind, CheckpointKind::weights);
  EXPECT_EQ(c.meta.version, 0);
  EXPECT_EQ(c.meta.scale, 'n');
  EXPECT_EQ(c.meta.nc, 3);
  EXPECT_EQ(c.meta.names, (std::vector<std::string>{"a", "", "c"}));
  EXPECT_EQ(c.meta.translator, "none");
  EXPECT_EQ(c.meta.source, "ultralytics yolov8n.pt");
  EXPECT_EQ(c.meta.imgsz, 0);
  EXPECT_EQ(c.meta.epoch, -1);
  // No metadata at all (converted by hand): the stem's width and the class bias tell.
  const Checkpoint bare = Checkpoint::load(write("bare.safetensors", trained_tensors(false), {}));
  EXPECT_EQ(bare.meta.scale, 'n');
  EXPECT_EQ(bare.meta.nc, 3);
  EXPECT_TRUE(bare.meta.names.empty());
  // Today's weights metadata: the old keys plus the format.
  YoloV8Options yo;
  yo.nc = 3;
  MetadataMap now = yolov8_metadata(YoloV8(yo), {"a", "b"}, "src");
  EXPECT_EQ(now, (MetadataMap{{"auxft.model", "yolov8n"}, {"auxft.nc", "3"}, {"auxft.names", R"(["a","b"])"},
                              {"auxft.source", "src"}, {"format", "auxft-weights-1"}}));
  EXPECT_EQ(CheckpointMeta::from_map(now, "now").version, 1);
}

// HEAD's fold_checkpoint metadata (the oracle cache's manifest was read).
MetadataMap old_frozen_metadata() {
  return {{"format", "auxft-frozen-1"},
          {"arch", "yolov8n"},
          {"nc", "3"},
          {"names", "person\ncar\ndog"},
          {"imgsz", "640"},
          {"strides", "8,16,32"},
          {"translator", "3x3"},
          {"resample", "reference"},
          {"oracle", "dinov2_vits14"},
          {"oracle_weights_hash", "ab12"},
          {"oracle_cache", "cache/pod"},
          {"source", "runs/train/exp/weights/best.safetensors"},
          {"source_sha256", std::string(64, 'f')}};
}

TEST(CheckpointSchema, ExportOfTheOldWriterLoads) {
  // The tensors that tell the scale, the class count and the Translator (folded: conv weight + bias).
  const NamedTensors tensors = {{"model.0.conv.weight", Tensor::zeros({16, 3, 3, 3})},
                                {"model.0.conv.bias", Tensor::zeros({16})},
                                {"model.22.cv3.0.2.bias", Tensor::zeros({3})},
                                {"fmap1.weight", Tensor::zeros({384, 64, 3, 3})}};
  const Checkpoint c = Checkpoint::load(write("old_frozen.safetensors", tensors, old_frozen_metadata()));
  EXPECT_EQ(c.meta.kind, CheckpointKind::frozen);
  EXPECT_TRUE(c.meta.is_frozen());
  EXPECT_EQ(c.meta.version, 1);
  EXPECT_EQ(c.meta.arch(), "yolov8n");
  EXPECT_EQ(c.meta.nc, 3);
  EXPECT_EQ(c.meta.names.size(), 3u);
  EXPECT_EQ(c.meta.imgsz, 640);
  EXPECT_EQ(c.meta.translator, "3x3");
  EXPECT_EQ(c.meta.oracle.name, "dinov2_vits14");
  EXPECT_EQ(c.meta.oracle.weights_hash, "ab12");
  EXPECT_EQ(c.meta.oracle.cache, "cache/pod");
  EXPECT_EQ(c.meta.source, "runs/train/exp/weights/best.safetensors");
  EXPECT_EQ(c.meta.source_sha256, std::string(64, 'f'));
  EXPECT_EQ(c.meta.to_map(), old_frozen_metadata());
  // Without a readable manifest the old writer wrote neither the cache nor the hash.
  MetadataMap no_manifest = old_frozen_metadata();
  no_manifest.erase("oracle_weights_hash");
  no_manifest.erase("oracle_cache");
  no_manifest["oracle"] = "cache/pod";
  EXPECT_EQ(CheckpointMeta::from_map(no_manifest, "x").to_map(), no_manifest);
}

// HEAD's make_state / save_training_state layout.
MetadataMap old_state_metadata() {
  return {{"format", "auxft-train-state-2"}, {"epoch", "3"},       {"step", "12"}, {"best_fitness", "0.10000000000000001"},
          {"best_epoch", "2"},               {"ema_updates", "12"}, {"epochs", "5"}};
}

NamedTensors old_state_tensors(bool with_model) {
  NamedTensors t;
  if (with_model) t.emplace_back("model/model.0.conv.weight", Tensor::full({2, 3}, 0.25));
  t.emplace_back("optim/0.0.m", Tensor::full({2, 3}, 1.0 / 3.0, DType::f64));
  t.emplace_back("optim/steps", Tensor::full({1}, 12.0, DType::f64));
  t.emplace_back("ema/model.0.conv.weight", Tensor::full({2, 3}, 0.5));
  return t;
}

TEST(CheckpointSchema, TrainingStatesOfTheOldWritersLoad) {
  const TrainingState s = TrainingState::load(write("old_state.safetensors", old_state_tensors(true), old_state_metadata()));
  EXPECT_EQ(s.meta.version, 2);
  EXPECT_EQ(s.meta.epoch, 3);
  EXPECT_EQ(s.meta.step, 12);
  EXPECT_EQ(s.meta.best_fitness, 0.1);
  EXPECT_EQ(s.meta.best_epoch, 2);
  EXPECT_EQ(s.meta.ema_updates, 12);
  EXPECT_EQ(s.meta.epochs, 5);
  ASSERT_EQ(s.model.size(), 1u);
  EXPECT_EQ(s.model[0].first, "model.0.conv.weight");
  ASSERT_EQ(s.optimizer.size(), 2u);
  EXPECT_EQ(s.optimizer[0].first, "0.0.m");
  EXPECT_EQ(s.optimizer[0].second.dtype(), DType::f64);
  EXPECT_EQ(s.optimizer[0].second.to_vector()[0], 1.0 / 3.0);  // f64 slots exact
  EXPECT_EQ(s.optimizer[1].first, "steps");
  ASSERT_EQ(s.ema.size(), 1u);
  EXPECT_EQ(s.ema[0].first, "model.0.conv.weight");
  EXPECT_EQ(s.meta.to_map(), old_state_metadata());
  // An older run's state: no format, no best_epoch, no model.
  MetadataMap older = old_state_metadata();
  older.erase("format");
  older.erase("best_epoch");
  const TrainingState o = TrainingState::load(write("older_state.safetensors", old_state_tensors(false), older));
  EXPECT_EQ(o.meta.version, 1);
  EXPECT_EQ(o.meta.best_epoch, -1);
  EXPECT_TRUE(o.model.empty());
  EXPECT_EQ(o.optimizer.size(), 2u);
}

TEST(CheckpointSchema, SavedFilesLoadBackAndNonFiniteTensorsAreRefused) {
  Checkpoint c = Checkpoint::load(write("src.safetensors", trained_tensors(), old_trainer_metadata()));
  const std::string path = temp_file("resaved.safetensors");
  c.save(path);
  EXPECT_EQ(read_safetensors(path).metadata, old_trainer_metadata());
  EXPECT_EQ(Checkpoint::load(path).meta.names, c.meta.names);
  c.tensors[0].second.data<float>()[0] = std::nanf("");
  const std::string bad = temp_file("nan.safetensors");
  const std::string what = auxft::testing::error_message<std::runtime_error>([&] { c.save(bad); });
  EXPECT_NE(what.find(bad + ": not written: tensor '" + c.tensors[0].first + "' holds NaN"), std::string::npos) << what;
  EXPECT_FALSE(fs::exists(bad));
}

// The message of from_map on the old trainer's metadata edited.
std::string from_map_error(const std::function<void(MetadataMap&)>& edit) {
  MetadataMap m = old_trainer_metadata();
  edit(m);
  return auxft::testing::error_message<std::runtime_error>([&] { CheckpointMeta::from_map(m, "w/last.safetensors"); });
}

TEST(CheckpointSchema, UnknownFormatOrVersionIsRefusedNamingIt) {
  EXPECT_EQ(from_map_error([](MetadataMap& m) { m["format"] = "auxft-checkpoint-2"; }),
            "w/last.safetensors: metadata format 'auxft-checkpoint-2' is not a format this build reads "
            "(auxft-weights-1, auxft-checkpoint-1, auxft-frozen-1)");
  EXPECT_NE(from_map_error([](MetadataMap& m) { m["format"] = "auxft-model-1"; }).find("format 'auxft-model-1' is not a format"),
            std::string::npos);
  EXPECT_EQ(from_map_error([](MetadataMap& m) { m["format"] = "auxft-train-state-2"; }),
            "w/last.safetensors: metadata format 'auxft-train-state-2' is a training state (resume reads it), not a model file");
  // A foreign format (safetensors.torch writes "pt") is plain weights.
  EXPECT_EQ(from_map_error([](MetadataMap& m) { m["format"] = "pt"; }), "");
  const std::string path = write("state_v3.safetensors", old_state_tensors(true), [] {
    MetadataMap m = old_state_metadata();
    m["format"] = "auxft-train-state-3";
    return m;
  }());
  EXPECT_EQ(auxft::testing::error_message<std::runtime_error>([&] { TrainingState::load(path); }),
            path + ": metadata format 'auxft-train-state-3' is not a training-state format this build reads "
                   "(auxft-train-state-1 ... auxft-train-state-2)");
}

TEST(CheckpointSchema, MissingOrMalformedFieldIsRefusedNamingIt) {
  EXPECT_EQ(from_map_error([](MetadataMap& m) { m.erase("auxft.nc"); }),
            "w/last.safetensors: metadata has no nc or auxft.nc (every auxft-checkpoint-1 file states it)");
  EXPECT_EQ(from_map_error([](MetadataMap& m) { m.erase("auxft.model"); }),
            "w/last.safetensors: metadata has no arch or auxft.model (every auxft-checkpoint-1 file states it)");
  EXPECT_EQ(from_map_error([](MetadataMap& m) { m["imgsz"] = "64x"; }),
            "w/last.safetensors: metadata imgsz '64x' is not an integer in [32, 8192]");
  EXPECT_EQ(from_map_error([](MetadataMap& m) { m["nc"] = "4"; }),
            "w/last.safetensors: metadata auxft.nc '3' disagrees with nc '4'");
  EXPECT_EQ(from_map_error([](MetadataMap& m) { m["epoch"] = "seven"; }),
            "w/last.safetensors: metadata epoch 'seven' is not an integer in [0, 1099511627776]");
  EXPECT_NE(from_map_error([](MetadataMap& m) { m["translator"] = "7x7"; }).find("metadata translator '7x7'"),
            std::string::npos);
  EXPECT_EQ(from_map_error([](MetadataMap& m) { m["names"] = "a\nb\nc\nd"; }),
            "w/last.safetensors: metadata names lists 4 names but nc is 3");
  for (const char* key : {"epoch", "step", "best_fitness"}) {
    MetadataMap m = old_state_metadata();
    m.erase(key);
    EXPECT_EQ(auxft::testing::error_message<std::runtime_error>([&] { TrainingStateMeta::from_map(m, "s"); }),
              std::string("s: metadata has no '") + key + "' (required)");
  }
  MetadataMap m = old_state_metadata();
  m["best_fitness"] = "0.1x";
  EXPECT_NE(auxft::testing::error_message<std::runtime_error>([&] { TrainingStateMeta::from_map(m, "s"); })
                .find("s: metadata best_fitness '0.1x'"),
            std::string::npos);
}

TEST(CheckpointSchema, MetadataDisagreeingWithTheTensorsIsRefused) {
  MetadataMap m = old_trainer_metadata();
  m["auxft.model"] = "yolov8s";
  const std::string path = write("wrong_scale.safetensors", trained_tensors(), m);
  EXPECT_EQ(auxft::testing::error_message<std::runtime_error>([&] { Checkpoint::load(path); }),
            path + ": model.0.conv.weight has shape [16, 3, 3, 3], but yolov8s expects 32 output channels");
  const std::string no_fmap = write("no_fmap.safetensors", trained_tensors(false), old_trainer_metadata());
  EXPECT_EQ(auxft::testing::error_message<std::runtime_error>([&] { Checkpoint::load(no_fmap); }),
            no_fmap + ": translator '3x3' in the metadata but no fmap* tensors");
}

}  // namespace
}  // namespace auxft::nn
