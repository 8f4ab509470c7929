// `auxft finetune-head`: the reference's finetune_core_icub.py (spec auxft.md
// §2.9) as `auxft train --train-only head` with the reference's fine-tune
// defaults: only the class branch model.22.cv3 trains, the model stays in
// eval mode, 10 epochs, batch 16, Adam lr 1e-3, weight decay 1e-4 on every
// trained tensor (one group, as the reference), no warm-up, cosine over the
// run, the 0.6/0.4 blend over all keys every 10 steps, detection loss only.
// The options are the rows of train/train_options.def, less those that
// concern distillation or that the fine-tune fixes.
#include <memory>
#include <set>
#include <string>

#include "apps/command.h"
#include "apps/train_cli.h"
#include "train/trainer.h"

namespace auxft::apps {
namespace {

// Rows of the train table that finetune-head does not offer: it never
// distils, and it fixes what it trains and how weight decay is grouped.
const std::set<std::string>& fixed_by_finetune() {
  static const std::set<std::string> names{"no-distill", "train-only",     "translator",    "resample",
                                           "colmap",     "oracle-cache",   "oracle",        "oracle-weights",
                                           "oracle-online", "decay-norm-and-bias"};
  return names;
}

// The reference fine-tune's settings over the train defaults.
train::TrainOptions finetune_defaults() {
  train::TrainOptions o;
  o.train_only = "head";
  o.distill = false;
  o.epochs = 10;
  o.batch = 16;
  o.lr = 1e-3;
  o.weight_decay = 1e-4;
  o.decay_norm_and_bias = true;  // one Adam group at wd 1e-4 over all of cv3
  o.warmup_iters = 0;
  o.ema = "blend";
  o.out = "runs/finetune/exp";
  return o;
}

void setup(CLI::App& root) {
  auto o = std::make_shared<train::TrainOptions>(finetune_defaults());
  CLI::App* cmd = root.add_subcommand(
      "finetune-head",
      "Fine-tune only the class branch (model.22.cv3) of a trained model, BN in eval mode, as the reference's "
      "finetune_core_icub.py (the CORe50 / iCubWorld dagger columns); the Translator is carried unchanged");
  for (const train::TrainOptionInfo& info : train::train_option_table())
    if (!fixed_by_finetune().count(info.cli)) add_train_option(*cmd, o, info);
  cmd->get_option("--weights")
      ->description("the trained model to fine-tune (.safetensors): its whole detector, class branch included, and "
                    "its Translator and ColMap, which are written unchanged into the output; required");
  cmd->callback([o, cmd] {
    train::TrainOptions opt = *o;
    if (!opt.resume && opt.data.empty()) throw CLI::RequiredError("--data (unless --resume)");
    if (!opt.resume && opt.weights.empty()) throw CLI::RequiredError("--weights (the model to fine-tune)");
    opt.explicit_options = given_options(*cmd);
    train::train(opt);
  });
}

}  // namespace

AUXFT_REGISTER_COMMAND(finetune_head, setup);

}  // namespace auxft::apps
