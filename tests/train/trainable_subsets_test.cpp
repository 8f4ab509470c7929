// --train-only head and translator (train/trainable_subset.h), the --ema
// model checkpoints (the shadow, as ultralytics saves it) and drop_last, on
// the tiny shapes data set: a head run changes model.22.cv3 and nothing else
// (BN statistics included) and carries the Translator through; a translator
// run leaves the detector bit for bit and lowers the distillation loss.
#include <gtest/gtest.h>

#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "nn/safetensors.h"
#include "tests/train/train_fixture.h"
#include "train/ema.h"
#include "train/trainer.h"

namespace auxft::train {
namespace {

using testing::invalid_argument_of;

namespace fs = std::filesystem;
using Tensors = std::map<std::string, std::vector<double>>;

Tensors read_tensors(const std::string& path, const std::string& prefix = "") {
  Tensors out;
  for (const auto& [name, t] : nn::read_safetensors(path, DType::f64).tensors)
    if (name.rfind(prefix, 0) == 0) out[name.substr(prefix.size())] = t.to_vector();
  return out;
}

bool starts_with(const std::string& s, const char* p) { return s.rfind(p, 0) == 0; }

const testing::TrainerFixture& fixture() { return testing::trainer_fixture(4); }

TrainOptions quick(const std::string& name) {
  TrainOptions o = testing::small_run(fixture(), name);
  o.batch = 2;
  o.epochs = 1;
  fs::remove_all(o.out);
  return o;
}

// A distilled model to start from (made once): detector, Translator, ColMap.
const std::string& base_weights() {
  static const std::string path = [] {
    TrainOptions o = quick("subset_base");
    o.colmap = true;
    return train(o).last;
  }();
  return path;
}

TEST(TrainOnlyHead, ChangesOnlyTheClassBranchAndCarriesTheTranslator) {
  const Tensors before = read_tensors(base_weights());
  TrainOptions o = quick("head");
  o.train_only = "head";
  o.distill = false;
  o.weights = base_weights();
  o.batch = 1;
  o.epochs = 3;  // 12 steps: the blend EMA (every 10) runs once
  o.lr = 1e-2;
  o.decay_norm_and_bias = true;
  const Tensors after = read_tensors(train(o).last);
  ASSERT_EQ(after.size(), before.size());
  int cv3_changed = 0, checked = 0;
  for (const auto& [name, values] : before) {
    ASSERT_TRUE(after.count(name)) << name;
    const bool trainable_cv3 = starts_with(name, "model.22.cv3") && name.find("running_") == std::string::npos &&
                               name.find("num_batches") == std::string::npos;
    if (trainable_cv3) {
      cv3_changed += after.at(name) != values;
    } else {
      EXPECT_EQ(after.at(name), values) << name << " changed";  // BN statistics, Translator and ColMap too
      ++checked;
    }
  }
  EXPECT_GT(cv3_changed, 10) << "the class branch did not train";
  EXPECT_GT(checked, 300);
  const auto meta_before = nn::read_safetensors(base_weights()).metadata;
  const auto meta_after = nn::read_safetensors((fs::path(o.out) / "weights" / "last.safetensors").string()).metadata;
  EXPECT_EQ(meta_after.at("translator"), meta_before.at("translator"));
}

TEST(TrainOnlyTranslator, LeavesTheDetectorAndLowersTheDistillationLoss) {
  const Tensors before = read_tensors(base_weights());
  TrainOptions o = quick("translator");
  o.train_only = "translator";
  o.weights = base_weights();
  o.epochs = 3;
  o.lr = 1e-2;
  o.ema = "model";  // the shadow of a detector that never changes is the detector
  int64_t trained = -1;
  TrainHooks hooks;
  hooks.on_batch_end = [&](int64_t, int64_t, const std::vector<Tensor>& params) {
    trained = 0;
    for (const Tensor& p : params) trained += p.numel();
  };
  const TrainResult r = train(o, hooks);
  const Tensors after = read_tensors(r.last);
  int64_t translator_size = 0;
  for (const auto& [name, values] : after) {
    if (starts_with(name, "model."))
      EXPECT_EQ(values, before.at(name)) << name << " changed";
    else
      translator_size += static_cast<int64_t>(values.size());
  }
  EXPECT_EQ(trained, translator_size) << "the optimizer holds more than the Translator";
  const double first = EpochSummary::value(r.epochs.front().val_loss, "distill");
  const double last = EpochSummary::value(r.epochs.back().val_loss, "distill");
  std::printf("translator only: val distill %.5f -> %.5f\n", first, last);
  EXPECT_LT(last, first);
}

TEST(TrainOnlyOptions, BadCombinationsAreNamed) {
  TrainOptions o = quick("options");
  o.train_only = "head";
  EXPECT_EQ(invalid_argument_of(o),
            "train: --train-only head needs --weights (the detector it starts from, class branch included)");
  o.weights = "/nonexistent.safetensors";
  EXPECT_EQ(invalid_argument_of(o),
            "train: --train-only head trains the class branch on the detection loss only; pass --no-distill (or "
            "use `auxft finetune-head`)");
  o.train_only = "translator";
  o.distill = false;
  EXPECT_EQ(invalid_argument_of(o),
            "train: --train-only translator trains the Translator by distillation; it cannot be combined with "
            "--no-distill");
  o.train_only = "backbone";
  EXPECT_EQ(invalid_argument_of(o), "train: train only 'backbone': expected all, head or translator");
}

// make_ema with a scope, by hand: keep 0.6 after 10 steps; "model.0.w" is
// fixed (untouched although live moved), the class branch is blended with
// blend_all (pre-training would copy it).
TEST(EmaScopeValues, FixedTensorsAreUntouchedAndBlendAllBlendsTheClassBranch) {
  NamedTensors live{{"model.0.w", Tensor::from_vector({1.0}, {1}, DType::f64)},
                    {"model.22.cv3.0.w", Tensor::from_vector({1.0}, {1}, DType::f64)}};
  EmaScope scope;
  scope.fixed = {"model.0.w"};
  scope.blend_all = true;
  auto blend = make_ema("blend", live, scope), model = make_ema("model", live, scope);
  live[0].second.fill_(2.0);
  live[1].second.fill_(2.0);
  model->update(live, 1);
  EXPECT_EQ(model->shadow()[0].second.to_vector(), (std::vector<double>{1.0}));
  EXPECT_GT(model->shadow()[1].second.to_vector()[0], 1.0);
  blend->update(live, 10);
  EXPECT_EQ(blend->shadow()[0].second.to_vector(), (std::vector<double>{1.0}));
  EXPECT_EQ(live[0].second.to_vector(), (std::vector<double>{2.0}));  // not loaded back either
  EXPECT_DOUBLE_EQ(blend->shadow()[1].second.to_vector()[0], 0.6 * 1.0 + 0.4 * 2.0);
  EXPECT_DOUBLE_EQ(live[1].second.to_vector()[0], 1.4);
}

TEST(EmaModelCheckpoints, LastHoldsTheShadowAndTheStateKeepsBoth) {
  TrainOptions o = quick("ema_model");
  o.ema = "model";
  o.batch = 1;
  o.lr = 1e-2;
  const TrainResult r = train(o);
  const Tensors last = read_tensors(r.last);
  const std::string state = (fs::path(r.run_dir) / "weights" / "last_state.safetensors").string();
  const Tensors shadow = read_tensors(state, "ema/"), live = read_tensors(state, "model/");
  int differ = 0;
  for (const auto& [name, values] : shadow) {
    EXPECT_EQ(last.at(name), values) << name;
    differ += live.at(name) != values;
  }
  EXPECT_GT(differ, 100) << "the state's live model should differ from its shadow";
  EXPECT_EQ(read_tensors(r.best), last);  // one validated epoch: best is that epoch's shadow
}

TEST(DropLast, DropsThePartialBatchAndRefusesAnEmptyEpoch) {
  TrainOptions o = quick("drop_last");
  o.batch = 3;  // 4 images: one full batch and a partial one
  o.max_batches = 0;
  int64_t steps = 0;
  TrainHooks hooks;
  hooks.on_batch_end = [&](int64_t, int64_t, const std::vector<Tensor>&) { ++steps; };
  train(o, hooks);
  EXPECT_EQ(steps, 1);
  o.drop_last = false;
  fs::remove_all(o.out);
  steps = 0;
  train(o, hooks);
  EXPECT_EQ(steps, 2);
  o.drop_last = true;
  o.batch = 5;
  try {
    train(o);
    FAIL() << "an epoch without batches trained";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("split 'train' has 4 images, fewer than --batch 5"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace auxft::train
