// The table of train options (train/train_options.def): args.yaml's exact
// text and order, one CLI name and args.yaml key per option, and the string
// choices train() refuses for API callers as the CLI does.
#include <gtest/gtest.h>

#include <set>
#include <stdexcept>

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

}  // namespace
}  // namespace auxft::train
