// `auxft train`'s options, from the one table train/train_options.def: the
// TrainOptions struct, a description of every option (for the CLI binding in
// apps/cmd_train.cpp), args.yaml writing and reading back on --resume, and the
// checks that train() makes for API callers too.
#pragma once

#include <cmath>
#include <cstdint>
#include <optional>
#include <set>
#include <string>
#include <variant>
#include <vector>

namespace auxft::train {

struct TrainOptions {
#define AUXFT_TRAIN_OPTION(member, type, default_value, ...) type member = default_value;
#include "train/train_options.def"
#undef AUXFT_TRAIN_OPTION
  // The options set explicitly, by their CLI names without "--" ("imgsz",
  // "oracle-cache", "no-distill", ...). With --resume, an explicit option that
  // differs from the run's args.yaml is an error; the others come from
  // args.yaml. Unset (API callers): every option counts as explicit.
  std::optional<std::set<std::string>> explicit_options;
  // --resume's argument: a run directory or a file in its weights/ ("" with
  // --resume alone: --out if given, else the newest run under --project).
  std::string resume_from;
};

// How an option appears on the command line (see train_options.def).
enum class CliKind { kValue, kFlag, kOffFlag, kNegatedFlag };

enum OptionFlag : unsigned {
  kPath = 1u << 0,              // resume compares the files, not the spelling
  kMayChangeOnResume = 1u << 1,  // --resume takes the given value (the others are fixed at the start)
  kNotReadBack = 1u << 2,        // written to args.yaml only (save_dir)
  kShowDefault = 1u << 3,        // the help shows "=default"
};

// The value an option accepts. kFinite and kChoices are checked by train()
// too (check_options); the others only by the CLI.
// kUnsigned: any 64-bit unsigned integer (the CLI refuses "-1", which would wrap).
struct OptionCheck {
  enum Kind { kNone, kExistingFile, kRange, kPositive, kAtLeast, kThreadCount, kFinite, kChoices, kUnsigned } kind =
      kNone;
  double min = 0, max = INFINITY;  // kRange, kAtLeast, kFinite
  bool min_allowed = true;         // kFinite: min itself is allowed
  // kPositive, kAtLeast, kFinite: the largest value a real run could use
  // (issue 15); above it is a typo or hostile input, refused up front with
  // "must be <= limit" before it sizes a loop or an allocation.
  double limit = INFINITY;
  std::vector<std::string> choices;
  OptionCheck up_to(double l) const {
    OptionCheck c = *this;
    c.limit = l;
    return c;
  }
};

using OptionField = std::variant<std::string TrainOptions::*, bool TrainOptions::*, int64_t TrainOptions::*,
                                 double TrainOptions::*, uint64_t TrainOptions::*>;

struct TrainOptionInfo {
  const char* member;       // the TrainOptions member's name
  OptionField field;
  const char* cli;          // long name without "--"
  CliKind cli_kind;
  const char* yaml;         // args.yaml key; nullptr: not recorded
  int yaml_order;           // the key's place in args.yaml
  const char* yaml_prefix;  // written before the value ("yolov8" + "n"), stripped on reading
  unsigned flags;           // OptionFlag bits
  OptionCheck check;
  const char* help;
  bool has(OptionFlag f) const { return (flags & f) != 0; }
};

// Every option, in the table's (and the CLI's) order.
const std::vector<TrainOptionInfo>& train_option_table();

// Throws std::invalid_argument for every bad value, with the rule in the
// message: what the CLI refuses too (each row's check), and the rules that
// join options (--imgsz a multiple of 32, and of 14 with an online oracle).
// train() calls it before reading any data.
void check_options(const TrainOptions& o);

// The rule a row's integer check states ("must be >= 1"); "" when v keeps it.
std::string integer_rule_error(const OptionCheck& c, int64_t v);

// The run directory before numbering: --out when given, else --project/--name.
std::string run_dir_base(const TrainOptions& o);

// args.yaml: the run's resolved options (ultralytics keys: lr0, model yolov8n, save_dir, ...).
std::string args_yaml_text(const TrainOptions& o);
void write_args_yaml(const std::string& path, const TrainOptions& o);
// The run --resume continues (see TrainOptions::resume_from); throws
// std::runtime_error when there is none.
std::string run_to_resume(const TrainOptions& given);
// The options to resume run_to_resume(given) with: its args.yaml, with out
// set to the run, resume, and the options flagged kMayChangeOnResume that
// were given. Throws std::runtime_error listing every explicit option that
// differs ("--epochs: 3 -> 4", the run's value and the new one), or when
// args.yaml is missing.
TrainOptions resume_options(const TrainOptions& given);

}  // namespace auxft::train
