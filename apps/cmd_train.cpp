// `auxft train`: YOLOv8 + AuXFT Translator training (train/trainer.h).
#include <cmath>
#include <cstdio>
#include <set>
#include <string>

#include "apps/command.h"
#include "train/trainer.h"

namespace auxft::apps {
namespace {

std::string shortest(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

// CLI11's PositiveNumber and Range let "nan" through (every comparison with
// NaN is false): a NaN lr trains to NaN weights.
CLI::Validator finite_number(double min, bool min_allowed, double max = INFINITY) {
  const std::string want = std::string(min_allowed ? ">= " : "> ") + shortest(min);
  return CLI::Validator(
      [=](std::string& text) -> std::string {
        double v = 0;
        if (!CLI::detail::lexical_cast(text, v) || !std::isfinite(v)) return "not a finite number: " + text;
        if (min_allowed ? v < min : v <= min) return "must be " + want + ", got " + text;
        if (v > max) return "must be <= " + shortest(max) + ", got " + text;
        return "";
      },
      "FINITE");
}

// The options given on the command line, by long name without "--" (for --resume's check).
std::set<std::string> given_options(const CLI::App& cmd) {
  std::set<std::string> given;
  for (const CLI::Option* opt : cmd.get_options())
    if (opt->count() > 0 && !opt->get_lnames().empty()) given.insert(opt->get_lnames().front());
  return given;
}

void setup(CLI::App& root) {
  auto o = std::make_shared<train::TrainOptions>();
  auto no_distill = std::make_shared<bool>(false);
  CLI::App* cmd = root.add_subcommand("train", "Train a YOLOv8 detector with AuXFT feature distillation");
  cmd->add_option("--data", o->data, "data.yaml (path, train, val, names); required unless --resume")
      ->check(CLI::ExistingFile);
  cmd->add_option("--oracle-cache", o->oracle_cache, "oracle feature cache made by `auxft cache-oracle`");
  cmd->add_option("--weights", o->weights, "initial YOLOv8 weights (.safetensors); the class branch is not copied")
      ->check(CLI::ExistingFile);
  cmd->add_option("--model", o->model_scale, "YOLOv8 scale")->capture_default_str()->check(CLI::IsMember({"n", "s", "m", "l", "x"}));
  cmd->add_option("--translator", o->translator, "Translator variant")
      ->capture_default_str()->check(CLI::IsMember({"1x1", "3x3", "5x5", "3x3-nonlinear"}));
  cmd->add_option("--resample", o->resample, "spatial resampling rule: reference code or paper (rho/delta)")
      ->capture_default_str()->check(CLI::IsMember({"reference", "paper"}));
  cmd->add_flag("--no-distill", *no_distill, "train the detector alone (no Translator, no oracle)");
  cmd->add_flag("--colmap", o->colmap, "also train the ColMap visualisation head");
  cmd->add_option("--imgsz", o->imgsz, "square input size (multiple of 32; the oracle cache must match)")
      ->capture_default_str()->check(CLI::Range(32, 4096));
  cmd->add_option("--epochs", o->epochs, "epochs")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--batch", o->batch, "images per batch")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--workers", o->workers, "data loading threads")->capture_default_str()->check(ThreadCount);
  cmd->add_option("--optimizer", o->optimizer, "adam (reference), adamw or sgd")
      ->capture_default_str()->check(CLI::IsMember({"adam", "adamw", "sgd"}));
  cmd->add_option("--lr", o->lr, "peak learning rate")->capture_default_str()->check(finite_number(0, false));
  cmd->add_option("--weight-decay", o->weight_decay, "peak weight decay (scaled with lr)")
      ->capture_default_str()->check(finite_number(0, true));
  cmd->add_flag("--decay-norm-and-bias", o->decay_norm_and_bias, "decay BN weights and biases too (the reference's behaviour)");
  cmd->add_option("--warmup-iters", o->warmup_iters, "linear warm-up iterations")->capture_default_str();
  cmd->add_option("--ema", o->ema, "blend (reference 0.6/0.4 every 10 steps), model (ultralytics ModelEMA) or none")
      ->capture_default_str()->check(CLI::IsMember({"blend", "model", "none"}));
  cmd->add_option("--grad-clip", o->grad_clip, "max gradient norm (0 = off)")
      ->capture_default_str()->check(finite_number(0, true));
  cmd->add_option("--val-iou", o->val_iou, "NMS IoU for validation")->capture_default_str()->check(finite_number(0, true, 1));
  cmd->add_option("--seed", o->seed, "random seed")->capture_default_str();
  cmd->add_option("--out", o->out, "run directory (incremented: exp, exp2, ...)")->capture_default_str();
  cmd->add_flag("--exist-ok", o->exist_ok, "reuse --out as it is");
  cmd->add_flag("--resume", o->resume,
                "continue the run in --out from its last completed epoch, with its args.yaml (options given "
                "again must match it; only --workers may change)");
  cmd->add_option("--max-batches", o->max_batches, "cap batches per epoch (0 = all)")->capture_default_str();
  cmd->add_option("--val-period", o->val_period, "validate every k epochs (and after the last)")
      ->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_flag("!--no-augment", o->augment, "disable flip and HSV augmentation");
  cmd->callback([o, no_distill, cmd] {
    train::TrainOptions opt = *o;
    opt.distill = !*no_distill;
    if (!opt.resume && opt.data.empty()) throw CLI::RequiredError("--data (unless --resume)");
    opt.explicit_options = given_options(*cmd);
    train::train(opt);
  });
}

}  // namespace

AUXFT_REGISTER_COMMAND(train, setup);

}  // namespace auxft::apps
