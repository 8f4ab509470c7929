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
struct OptionCheck {
  enum Kind { kNone, kExistingFile, kRange, kPositive, kThreadCount, kFinite, kChoices } kind = kNone;
  double min = 0, max = INFINITY;  // kRange, kFinite
  bool min_allowed = true;         // kFinite: min itself is allowed
  std::vector<std::string> choices;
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

// Throws std::invalid_argument for the bad values the CLI also refuses
// (non-finite or out-of-range numbers, strings outside their choices).
void check_options(const TrainOptions& o);

// args.yaml: the run's resolved options (ultralytics keys: lr0, model yolov8n, save_dir, ...).
std::string args_yaml_text(const TrainOptions& o);
void write_args_yaml(const std::string& path, const TrainOptions& o);
// The options to resume the run in given.out with: its args.yaml, with
// given's out, resume and the options flagged kMayChangeOnResume that
// were given. Throws std::runtime_error naming every explicit option that
// differs (the option, the run's value and the new one), or when args.yaml is missing.
TrainOptions resume_options(const TrainOptions& given);

}  // namespace auxft::train
