// The table of train options (train/train_options.def): args.yaml's exact
// text and order, one CLI name and args.yaml key per option, and the string
// choices train() refuses for API callers as the CLI does.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <set>
#include <stdexcept>
#include <variant>

#include "tests/support/temp_dirs.h"
#include "train/train_options.h"

namespace auxft::train {
namespace {

TEST(TrainOptionsTable, DefaultArgsYamlIsUltralyticsOrdered) {
  EXPECT_EQ(args_yaml_text(TrainOptions{}),
            "task: detect\nmode: train\ndata: \"\"\noracle_cache: \"\"\nweights: \"\"\nmodel: yolov8n\n"
            "translator: 3x3\nresample: reference\ndistill: true\ncolmap: false\nimgsz: 672\nepochs: 50\n"
            "batch: 16\nworkers: 2\noptimizer: adam\nlr0: 0.001\nweight_decay: 0.0001\n"
            "decay_norm_and_bias: false\nwarmup_iters: 1000\nema: blend\ngrad_clip: 0\n"
            "val_iou: 0.6\nseed: 42\naugment: true\nval_period: 1\nmax_batches: 0\n"
            "save_dir: \"\"\npatience: 100\nsave_period: -1\nproject: runs/detect\nname: train\n"  // issue 14
            "oracle: builtin\noracle_weights: \"\"\noracle_online: false\nmosaic: 1\n"
            "val_multi_label: false\ndrop_last: true\ntrain_only: all\n"
            "ddp_bucket_mb: 4\nbn_eval: false\nallow_outside_root: false\nema_blend_bn: false\n");  // issue 13
}

TEST(TrainOptionsTable, NamesAndKeysAreUnique) {
  std::set<std::string> cli, yaml;
  std::set<int> order;
  for (const TrainOptionInfo& info : train_option_table()) {
    EXPECT_TRUE(cli.insert(info.cli).second) << info.cli;
    if (info.yaml) {
      EXPECT_TRUE(yaml.insert(info.yaml).second) << info.yaml;
      EXPECT_TRUE(order.insert(info.yaml_order).second) << info.yaml;
    }
  }
  EXPECT_EQ(cli.size(), 42u);   // + H3b: oracle, oracle-weights, oracle-online, mosaic; + H5: val-multi-label,
  EXPECT_EQ(yaml.size(), 40u);  //   no-drop-last, train-only; + issue 13: ddp-bucket-mb, bn-eval; + issue 14:
                                //   patience, save-period, project, name, ema-blend-bn; + issue 15: allow-outside-root
}

std::string invalid_argument_of(const TrainOptions& o) {
  try {
    check_options(o);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(TrainOptionsTable, ChoicesAreCheckedOnce) {
  TrainOptions o;
  EXPECT_EQ(invalid_argument_of(o), "");
  o.optimizer = "rmsprop";
  EXPECT_EQ(invalid_argument_of(o), "train: optimizer 'rmsprop': expected adam, adamw or sgd");
  o = TrainOptions{};
  o.translator = "7x7";
  EXPECT_EQ(invalid_argument_of(o), "train: translator '7x7': expected 1x1, 3x3, 5x5 or 3x3-nonlinear");
  o = TrainOptions{};
  o.ema = "swa";
  EXPECT_EQ(invalid_argument_of(o), "train: ema 'swa': expected blend, model or none");
  o = TrainOptions{};
  o.val_iou = 1.5;
  EXPECT_EQ(invalid_argument_of(o), "train: --val-iou must be in [0, 1], got 1.5");
}

// Issue 15: every number option has an upper bound, so no value read from
// args.yaml (--resume) or given to train() sizes a loop or an allocation
// unchecked; a new numeric row without one fails here.
TEST(TrainOptionsTable, EveryNumberOptionHasAnUpperBound) {
  for (const TrainOptionInfo& info : train_option_table()) {
    if (std::holds_alternative<std::string TrainOptions::*>(info.field) ||
        std::holds_alternative<bool TrainOptions::*>(info.field))
      continue;
    const OptionCheck& c = info.check;
    const bool integer_floor = c.kind == OptionCheck::kPositive || c.kind == OptionCheck::kAtLeast;
    const bool bounded = c.kind == OptionCheck::kThreadCount || c.kind == OptionCheck::kUnsigned ||
                         (c.kind == OptionCheck::kRange && std::isfinite(c.max)) ||
                         (c.kind == OptionCheck::kFinite && (std::isfinite(c.max) || std::isfinite(c.limit))) ||
                         (integer_floor && std::isfinite(c.limit));
    EXPECT_TRUE(bounded) << "--" << info.cli << " has no upper bound";
  }
}

TEST(TrainOptionsTable, UpperLimitsAreCheckedForApiCallersToo) {
  auto with = [](auto set) {
    TrainOptions o;
    set(o);
    return invalid_argument_of(o);
  };
  EXPECT_EQ(with([](TrainOptions& o) { o.batch = 4097; }), "train: --batch 4097: must be <= 4096");
  EXPECT_EQ(with([](TrainOptions& o) { o.batch = 4096; }), "");
  EXPECT_EQ(with([](TrainOptions& o) { o.epochs = 1000000000000; }),
            "train: --epochs 1000000000000: must be <= 100000");
  EXPECT_EQ(with([](TrainOptions& o) { o.val_period = 100001; }), "train: --val-period 100001: must be <= 100000");
  EXPECT_EQ(with([](TrainOptions& o) { o.patience = 100001; }), "train: --patience 100001: must be <= 100000");
  EXPECT_EQ(with([](TrainOptions& o) { o.save_period = 100001; }), "train: --save-period 100001: must be <= 100000");
  EXPECT_EQ(with([](TrainOptions& o) { o.warmup_iters = 1000000001; }),
            "train: --warmup-iters 1000000001: must be <= 1000000000");
  EXPECT_EQ(with([](TrainOptions& o) { o.max_batches = INT64_MAX; }),
            "train: --max-batches 9223372036854775807: must be <= 1000000000");
  EXPECT_EQ(with([](TrainOptions& o) { o.lr = 10.5; }), "train: --lr must be <= 10, got 10.5");
  EXPECT_EQ(with([](TrainOptions& o) { o.lr = 10; }), "");
  EXPECT_EQ(with([](TrainOptions& o) { o.weight_decay = 2; }), "train: --weight-decay must be <= 1, got 2");
  EXPECT_EQ(with([](TrainOptions& o) { o.grad_clip = 1e12; }), "train: --grad-clip must be <= 100000, got 1e+12");
  EXPECT_EQ(with([](TrainOptions& o) { o.ddp_bucket_mb = 5000; }), "train: --ddp-bucket-mb must be <= 4096, got 5000");
  // Read back from a hand-edited args.yaml on --resume: the same check (train() runs it after resume_options).
  const std::filesystem::path run = auxft::testing::process_temp_dir("train_options_limits") / "run";
  std::filesystem::create_directories(run);
  std::string yaml = args_yaml_text(TrainOptions{});
  yaml.replace(yaml.find("batch: 16\n"), 10, "batch: 100000\n");
  std::ofstream(run / "args.yaml") << yaml;
  TrainOptions given;
  given.resume = true;
  given.out = run.string();
  given.explicit_options = std::set<std::string>{};
  const TrainOptions resumed = resume_options(given);
  EXPECT_EQ(resumed.batch, 100000);
  EXPECT_EQ(invalid_argument_of(resumed), "train: --batch 100000: must be <= 4096");
  // Below the minimum and NaN keep their messages.
  EXPECT_EQ(with([](TrainOptions& o) { o.lr = NAN; }), "train: --lr must be a finite number > 0, got nan");
  EXPECT_EQ(with([](TrainOptions& o) { o.batch = -1; }), "train: --batch -1: must be >= 1");
}

}  // namespace
}  // namespace auxft::train
