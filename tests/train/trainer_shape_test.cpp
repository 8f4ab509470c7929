// The trainer's shape (issue 10 item 5): the distillation sum written once,
// results.csv and the progress bar built from the model's loss names, the
// EMA weights swapped back when validation throws, and a NaN stop in the
// first epoch saving the BN statistics from before the failing step.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include "core/ops/ops.h"
#include "core/random.h"
#include "nn/safetensors.h"
#include "nn/translator.h"
#include "tests/train/train_fixture.h"
#include "train/distillation_loss.h"
#include "train/trainer.h"

namespace auxft::train {
namespace {

namespace fs = std::filesystem;

// 2 images at 224 px, batch 1: two steps per epoch, validated every epoch.
TrainOptions tiny_run(const std::string& name) {
  TrainOptions o = testing::small_run(testing::trainer_fixture(2, 224), name);
  o.batch = 1;
  o.epochs = 1;
  fs::remove_all(o.out);
  return o;
}

Tensor random_map(Generator& g) {
  std::vector<double> v(2 * 6 * 3 * 3);
  for (double& x : v) x = g.uniform(-1, 1);
  return Tensor::from_vector(v, {2, 6, 3, 3}, DType::f64);
}

TEST(DistillationLoss, IsTheSumOverTheTranslatorOutputsOfMseAndL1) {
  Generator g(3);
  const Tensor O = random_map(g);
  const std::vector<Tensor> R{random_map(g), random_map(g), random_map(g)};
  // The reference's expression, bit for bit.
  const Tensor expected = add(add(nn::reconstruction_loss(R[0], O), nn::reconstruction_loss(R[1], O)),
                              nn::reconstruction_loss(R[2], O));
  EXPECT_EQ(distillation_loss(R, O).item(), expected.item());
  // And its value, written out: sum_i mean((R_i - O)^2) + mean(|R_i - O|).
  const std::vector<double> o = O.to_vector();
  double manual = 0;
  for (const Tensor& r : R) {
    const std::vector<double> x = r.to_vector();
    double se = 0, ae = 0;
    for (size_t k = 0; k < x.size(); ++k) {
      se += (x[k] - o[k]) * (x[k] - o[k]);
      ae += std::abs(x[k] - o[k]);
    }
    manual += se / static_cast<double>(x.size()) + ae / static_cast<double>(x.size());
  }
  EXPECT_NEAR(distillation_loss(R, O).item(), manual, 1e-12);
  EXPECT_THROW(distillation_loss({}, O), std::invalid_argument);
}

std::vector<std::string> csv_cells(const std::string& line) {
  std::vector<std::string> cells;
  std::stringstream ss(line);
  for (std::string c; std::getline(ss, c, ',');) {
    c.erase(0, c.find_first_not_of(' '));
    cells.push_back(c);
  }
  return cells;
}

// The columns users and the plot read (ecosystem.md §1.5 plus ours), from the model's names.
TEST(TrainerShape, ResultsCsvAndProgressColumnsComeFromTheModelsLossNames) {
  TrainOptions o = tiny_run("shape_columns");
  ::testing::internal::CaptureStderr();
  const TrainResult r = train(o);
  const std::string err = ::testing::internal::GetCapturedStderr();
  std::ifstream f(fs::path(r.run_dir) / "results.csv");
  std::string header, row;
  std::getline(f, header);
  std::getline(f, row);
  EXPECT_EQ(csv_cells(header),
            (std::vector<std::string>{"epoch", "time", "train/box_loss", "train/cls_loss", "train/dfl_loss",
                                      "train/distill_loss", "metrics/precision(B)", "metrics/recall(B)",
                                      "metrics/mAP50(B)", "metrics/mAP50-95(B)", "val/box_loss", "val/cls_loss",
                                      "val/dfl_loss", "val/distill_loss", "val/cos_sim", "lr/pg0", "lr/pg1",
                                      "lr/pg2"}));
  // The row holds the summary's values, in the columns' order.
  ASSERT_EQ(r.epochs.size(), 1u);
  const EpochSummary& s = r.epochs[0];
  const std::vector<std::string> cells = csv_cells(row);
  ASSERT_EQ(cells.size(), 18u) << row;
  auto near = [&](size_t col, double v) { EXPECT_NEAR(std::stod(cells[col]), v, 1e-5 * std::abs(v) + 1e-12) << col; };
  near(2, EpochSummary::value(s.train_loss, "box"));
  near(5, EpochSummary::value(s.train_loss, "distill"));
  near(8, s.map50);
  near(13, EpochSummary::value(s.val_loss, "distill"));
  near(14, EpochSummary::value(s.val_metrics, "cos_sim"));
  EXPECT_GT(EpochSummary::value(s.train_loss, "distill"), 0.0);
  EXPECT_GT(EpochSummary::value(s.val_metrics, "cos_sim"), -1.0);
  EXPECT_THROW(EpochSummary::value(s.val_metrics, "nope"), std::out_of_range);
  // The progress bar's postfix and the validation table, as before.
  EXPECT_TRUE(std::regex_search(err, std::regex("2/2 .* box [-0-9.e+]+ cls [-0-9.e+]+ dfl [-0-9.e+]+ distill "
                                                "[-0-9.e+]+ total [-0-9.e+]+\n")))
      << err;
  EXPECT_NE(err.find("                 Class     Images      Box(P          R      mAP50  mAP50-95)  cos(R1,O)\n"),
            std::string::npos)
      << err;
}

// Issue 14 item 7: without a Translator there is no distillation to log, so
// no distill or cos_sim column, progress item or validation-table column.
TEST(TrainerShape, NoDistillRunLogsNoDistillationColumns) {
  TrainOptions o = tiny_run("shape_no_distill");
  o.distill = false;
  ::testing::internal::CaptureStderr();
  const TrainResult r = train(o);
  const std::string err = ::testing::internal::GetCapturedStderr();
  std::ifstream f(fs::path(r.run_dir) / "results.csv");
  std::string header, row;
  std::getline(f, header);
  std::getline(f, row);
  EXPECT_EQ(csv_cells(header),
            (std::vector<std::string>{"epoch", "time", "train/box_loss", "train/cls_loss", "train/dfl_loss",
                                      "metrics/precision(B)", "metrics/recall(B)", "metrics/mAP50(B)",
                                      "metrics/mAP50-95(B)", "val/box_loss", "val/cls_loss", "val/dfl_loss", "lr/pg0",
                                      "lr/pg1", "lr/pg2"}));
  EXPECT_EQ(csv_cells(row).size(), 15u) << row;
  ASSERT_EQ(r.epochs.size(), 1u);
  EXPECT_THROW(EpochSummary::value(r.epochs[0].train_loss, "distill"), std::out_of_range);
  EXPECT_THROW(EpochSummary::value(r.epochs[0].val_loss, "distill"), std::out_of_range);
  EXPECT_TRUE(r.epochs[0].val_metrics.empty());
  EXPECT_TRUE(std::regex_search(err, std::regex("2/2 .* box [-0-9.e+]+ cls [-0-9.e+]+ dfl [-0-9.e+]+ total [-0-9.e+]+\n")))
      << err;
  // No distillation loss in the progress postfix ("distill 1.23"); the
  // teacher line and the run dir name may say "distill".
  EXPECT_FALSE(std::regex_search(err, std::regex("distill [-0-9]"))) << err;
  EXPECT_EQ(err.find("cos(R1,O)"), std::string::npos) << err;
  EXPECT_NE(err.find("                 Class     Images      Box(P          R      mAP50  mAP50-95)\n"),
            std::string::npos)
      << err;
}

std::vector<std::vector<double>> values_of(const std::vector<Tensor>& ts) {
  std::vector<std::vector<double>> v;
  for (const Tensor& t : ts) v.push_back(t.to_vector());
  return v;
}

// ModelEma: validation runs on the shadow. A hook that throws in the middle
// of it must leave the live weights in the model, not the shadow.
TEST(TrainerShape, ValidationThatThrowsPutsTheLiveWeightsBack) {
  TrainOptions o = tiny_run("shape_ema_throw");
  o.ema = "model";
  std::vector<Tensor> params;  // the live tensors (shared storage)
  std::vector<std::vector<double>> after_last_step;
  bool shadow_was_in = false;
  TrainHooks hooks;
  hooks.on_batch_end = [&](int64_t, int64_t, const std::vector<Tensor>& p) {
    params = p;
    after_last_step = values_of(p);
  };
  hooks.on_val_batch_end = [&](int64_t) {
    shadow_was_in = values_of(params) != after_last_step;
    throw std::runtime_error("hook: stop in validation");
  };
  try {
    train(o, hooks);
    FAIL() << "the hook's exception was swallowed";
  } catch (const std::runtime_error& e) {
    EXPECT_EQ(std::string(e.what()), "hook: stop in validation");
  }
  ASSERT_FALSE(params.empty());
  EXPECT_TRUE(shadow_was_in) << "validation did not run on the EMA weights: the test proves nothing";
  EXPECT_TRUE(values_of(params) == after_last_step) << "the EMA weights stayed in the live model";
}

// A NaN loss at the second step of a new run saves the model from before that
// step: its BN running statistics too, although the failing forward updated
// them. That model is the one a run of only the first step ends with.
TEST(TrainerShape, NanStopInTheFirstEpochSavesTheBnStatisticsFromBeforeTheStep) {
  TrainOptions one_step = tiny_run("shape_one_step");
  one_step.max_batches = 1;
  train(one_step);
  TrainOptions stopped = tiny_run("shape_nan_second_step");
  TrainHooks hooks;
  hooks.on_loss = [](int64_t epoch, int64_t iter, double& loss) {
    if (epoch == 0 && iter == 1) loss = std::nan("");
  };
  EXPECT_THROW(train(stopped, hooks), std::runtime_error);
  const nn::SafetensorsFile a = nn::read_safetensors((fs::path(one_step.out) / "weights" / "last.safetensors").string());
  const nn::SafetensorsFile b = nn::read_safetensors((fs::path(stopped.out) / "weights" / "last.safetensors").string());
  EXPECT_EQ(b.metadata.at("epoch"), "0");
  ASSERT_EQ(a.tensors.size(), b.tensors.size());
  int running_stats = 0;
  for (size_t i = 0; i < a.tensors.size(); ++i) {
    ASSERT_EQ(a.tensors[i].first, b.tensors[i].first);
    EXPECT_EQ(a.tensors[i].second.to_vector(), b.tensors[i].second.to_vector()) << a.tensors[i].first;
    running_stats += a.tensors[i].first.find("running_mean") != std::string::npos;
  }
  EXPECT_GT(running_stats, 50);
}

}  // namespace
}  // namespace auxft::train
