// The trainer end to end on a tiny data set: overfitting (the detector learns
// 8 images, the Translator matches the oracle), bit-for-bit resume, and a
// clean stop with a usable checkpoint on a NaN loss.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "nn/safetensors.h"
#include "tests/support/checkpoint_compare.h"
#include "tests/train/train_fixture.h"
#include "train/trainer.h"

namespace auxft::train {
namespace {

namespace fs = std::filesystem;

using testing::small_run;
using Fixture = testing::TrainerFixture;

const Fixture& fixture(int n) { return testing::trainer_fixture(n); }

TEST(Trainer, overfits_eight_images_and_distills) {
  const Fixture& f = fixture(8);
  TrainOptions o = small_run(f, "overfit");
  // Batch 2: four optimizer (and BN running-statistics) updates per epoch.
  // With BN momentum 0.03 the running variance keeps 0.97^k of its initial 1;
  // the first layers' true variances here are ~1e-3, so eval mode needs k of
  // several hundred before it behaves like training mode.
  o.batch = 2;
  o.val_period = 30;
  const char* e = std::getenv("AUXFT_OVERFIT_EPOCHS");
  o.epochs = e ? std::atoi(e) : 60;  // measured: mAP50 0.995 by epoch 50 (200 steps), 0.15 at 25
  o.lr = 2e-3;
  o.ema = "none";
  o.augment = false;
  // The defaults this was measured with before the reference's became ours
  // (measured with the reference's: mAP50 0.889 at 60 epochs).
  o.grad_clip = 10;
  o.val_iou = 0.7;
  o.val_multi_label = true;
  TrainResult r = train(o);
  const EpochSummary& last = r.epochs.back();
  const double val_cos = EpochSummary::value(last.val_metrics, "cos_sim");
  std::printf("overfit: %d epochs: mAP50 %.3f mAP50-95 %.3f cos(R1,O) %.3f\n", static_cast<int>(o.epochs), last.map50,
              last.map50_95, val_cos);
  EXPECT_GE(last.map50, 0.9);
  EXPECT_GT(val_cos, 0.8);
  EXPECT_TRUE(fs::exists(fs::path(r.run_dir) / "results.csv"));
  EXPECT_TRUE(fs::exists(fs::path(r.run_dir) / "results.png"));
  EXPECT_TRUE(fs::exists(r.best));
}

using auxft::testing::expect_same_tensors;

TEST(Trainer, resume_continues_bit_for_bit) {
  const Fixture& f = fixture(4);
  TrainOptions o = small_run(f, "straight");
  o.batch = 2;  // 2 iterations per epoch; augmentation and the blend EMA stay on
  o.epochs = 2;
  o.ema = "blend";
  train(o);
  TrainOptions a = small_run(f, "interrupted");
  a.batch = 2;
  a.epochs = 2;
  a.ema = "blend";
  // First run: stop after epoch 1 by making the second epoch fail before its first step.
  TrainHooks nan_in_epoch_two;
  nan_in_epoch_two.on_loss = [](int64_t epoch, int64_t, double& loss) { loss += epoch == 1 ? std::nan("") : 0.0; };
  EXPECT_THROW(train(a, nan_in_epoch_two), std::runtime_error);
  // The NaN stop kept epoch 1's checkpoint; resume from it.
  a.resume = true;
  train(a);
  expect_same_tensors(f.dir / "runs" / "straight" / "weights" / "last.safetensors",
                      f.dir / "runs" / "interrupted" / "weights" / "last.safetensors");
  expect_same_tensors(f.dir / "runs" / "straight" / "weights" / "last_state.safetensors",
                      f.dir / "runs" / "interrupted" / "weights" / "last_state.safetensors");
  // Resuming a finished run is refused with the ultralytics wording.
  try {
    train(a);
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("nothing to resume"), std::string::npos) << e.what();
  }
}

TEST(Trainer, nan_loss_stops_with_a_usable_checkpoint) {
  const Fixture& f = fixture(4);
  TrainOptions o = small_run(f, "nan");
  o.batch = 2;
  o.epochs = 3;
  TrainHooks hooks;
  hooks.on_loss = [](int64_t epoch, int64_t iter, double& loss) { loss += epoch == 0 && iter == 1 ? std::nan("") : 0.0; };
  try {
    train(o, hooks);
    FAIL() << "training went on through a NaN loss";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("NaN"), std::string::npos) << msg;
    EXPECT_NE(msg.find("epoch 1, iteration 2"), std::string::npos) << msg;
    EXPECT_NE(msg.find("last.safetensors"), std::string::npos) << msg;
  }
  // The checkpoint holds finite weights (those after the one good step) and loads.
  const std::string ckpt = (f.dir / "runs" / "nan" / "weights" / "last.safetensors").string();
  nn::SafetensorsFile file = nn::read_safetensors(ckpt);
  ASSERT_FALSE(file.tensors.empty());
  for (const auto& [name, t] : file.tensors)
    for (double v : t.to_vector()) ASSERT_TRUE(std::isfinite(v)) << name;
  EXPECT_EQ(file.metadata.at("epoch"), "0");
  // No epoch completed: no training state, so --resume does not restart from mid-epoch weights.
  EXPECT_FALSE(fs::exists(f.dir / "runs" / "nan" / "weights" / "last_state.safetensors"));
}

}  // namespace
}  // namespace auxft::train
