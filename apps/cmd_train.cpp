// `auxft train`: YOLOv8 + AuXFT Translator training (train/trainer.h); the
// options are the rows of train/train_options.def.
#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <memory>
#include <set>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "apps/command.h"
#include "apps/train_cli.h"
#include "dist/process_group.h"
#include "train/trainer.h"
#include "util/parse.h"

namespace auxft::apps {
namespace {

std::string shortest(double v) {
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general);
  return std::string(buf, res.ptr);
}

// kPositive, kAtLeast and kRange: an integer, and the row's rule in the message
// ("must be >= 1, got 0"), the same rule check_options applies. The text is
// read strictly (util::parse_int64): CLI11's lexical_cast let
// "100000000000000000000" through as a huge --batch.
CLI::Validator integer_rule(const train::OptionCheck& c) {
  return CLI::Validator(
      [c](std::string& text) -> std::string {
        int64_t v = 0;
        try {
          v = util::parse_int64(text, "option");
        } catch (const std::out_of_range&) {  // beyond 64 bits: past the row's bound on that side
          v = text.starts_with('-') ? INT64_MIN : INT64_MAX;
        } catch (const std::invalid_argument&) {
          return "not an integer: " + text;
        }
        const std::string why = train::integer_rule_error(c, v);
        return why.empty() ? "" : why + ", got " + text;
      },
      c.kind == train::OptionCheck::kRange      ? shortest(c.min) + ".." + shortest(c.max)
      : c.kind == train::OptionCheck::kPositive ? "POSITIVE"
      : c.min == 0                              ? "NON-NEGATIVE"
                                                : ">=" + shortest(c.min));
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

// kUnsigned (--seed): CLI11 reads "-1" into a uint64_t as 18446744073709551615.
CLI::Validator unsigned_integer() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        try {
          util::parse_uint64(text, "option");
          return "";
        } catch (const std::exception&) {
          return "must be an integer in [0, 18446744073709551615], got " + text;
        }
      },
      "UINT64");
}

}  // namespace

// The options given on the command line, by long name without "--" (for --resume's check).
std::set<std::string> given_options(const CLI::App& cmd) {
  std::set<std::string> given;
  for (const CLI::Option* opt : cmd.get_options())
    if (opt->count() > 0 && !opt->get_lnames().empty()) given.insert(opt->get_lnames().front());
  return given;
}

namespace {

CLI::Validator validator_for(const train::OptionCheck& c) {
  switch (c.kind) {
    case train::OptionCheck::kExistingFile: return CLI::ExistingFile;
    case train::OptionCheck::kRange:
    case train::OptionCheck::kAtLeast:
    case train::OptionCheck::kPositive: return integer_rule(c);
    case train::OptionCheck::kThreadCount: return ThreadCount;
    case train::OptionCheck::kFinite: return finite_number(c.min, c.min_allowed, std::min(c.max, c.limit));
    case train::OptionCheck::kUnsigned: return unsigned_integer();
    case train::OptionCheck::kChoices: return CLI::IsMember(c.choices);
    case train::OptionCheck::kNone: break;
  }
  return CLI::Validator();
}

// `--resume [RUN]`: a flag that may name the run (TrainOptions::resume_from).
void add_resume_option(CLI::App& cmd, const std::shared_ptr<train::TrainOptions>& o,
                       const train::TrainOptionInfo& info) {
  cmd.add_option_function<std::vector<std::string>>(
         "--resume",
         [o](const std::vector<std::string>& v) {
           o->resume = true;
           o->resume_from = v.empty() ? "" : v.front();
         },
         info.help)
      ->expected(0, 1)
      ->type_name("[RUN_DIR|LAST_FILE]");
}

}  // namespace

// One row of train/train_options.def on the command line, bound to o.
void add_train_option(CLI::App& cmd, const std::shared_ptr<train::TrainOptions>& o,
                      const train::TrainOptionInfo& info) {
  const std::string name = std::string("--") + info.cli;
  switch (info.cli_kind) {
    case train::CliKind::kValue: {
      CLI::Option* opt =
          std::visit([&](auto field) { return cmd.add_option(name, (*o).*field, info.help); }, info.field);
      if (info.has(train::kShowDefault)) opt->capture_default_str();
      if (info.check.kind != train::OptionCheck::kNone) opt->check(validator_for(info.check));
      return;
    }
    case train::CliKind::kFlag:
      if (std::string_view(info.cli) == "resume") return add_resume_option(cmd, o, info);
      cmd.add_flag(name, (*o).*std::get<bool train::TrainOptions::*>(info.field), info.help);
      return;
    case train::CliKind::kOffFlag: {
      bool train::TrainOptions::*field = std::get<bool train::TrainOptions::*>(info.field);
      cmd.add_flag_function(name, [o, field](std::int64_t) { (*o).*field = false; }, info.help);
      return;
    }
    case train::CliKind::kNegatedFlag:
      cmd.add_flag("!" + name, (*o).*std::get<bool train::TrainOptions::*>(info.field), info.help);
      return;
  }
}

namespace {

void setup(CLI::App& root) {
  auto o = std::make_shared<train::TrainOptions>();
  CLI::App* cmd = root.add_subcommand("train", "Train a YOLOv8 detector with AuXFT feature distillation");
  for (const train::TrainOptionInfo& info : train::train_option_table()) add_train_option(*cmd, o, info);
  cmd->callback([o, cmd] {
    train::TrainOptions opt = *o;
    if (!opt.resume && opt.data.empty()) throw CLI::RequiredError("--data (unless --resume)");
    opt.explicit_options = given_options(*cmd);
    const dist::ProcessGroup& world = dist::world();
    if (world.size() == 1) return train::train(opt), void();
    // Data-parallel: an error on one rank ends the job instead of leaving the others waiting in a collective.
    try {
      train::train(opt);
    } catch (const std::exception& e) {
      world.abort(e.what());
    }
  });
}

}  // namespace

AUXFT_REGISTER_COMMAND(train, setup);

}  // namespace auxft::apps
