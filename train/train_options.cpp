#include "train/train_options.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <stdexcept>

#include "nn/translator.h"
#include "oracle/oracle.h"
#include "util/atomic_file.h"
#include "util/threads.h"

namespace auxft::train {

namespace fs = std::filesystem;

namespace {

// The check column of train_options.def.
OptionCheck check_of(OptionCheck::Kind kind, double min = 0, double max = INFINITY, bool min_allowed = true) {
  OptionCheck c;
  c.kind = kind;
  c.min = min;
  c.max = max;
  c.min_allowed = min_allowed;
  return c;
}
OptionCheck none() { return {}; }
OptionCheck existing_file() { return check_of(OptionCheck::kExistingFile); }
OptionCheck positive() { return check_of(OptionCheck::kPositive); }
OptionCheck thread_count() { return check_of(OptionCheck::kThreadCount); }
OptionCheck range(double lo, double hi) { return check_of(OptionCheck::kRange, lo, hi); }
OptionCheck at_least(double lo) { return check_of(OptionCheck::kAtLeast, lo); }
OptionCheck any_uint64() { return check_of(OptionCheck::kUnsigned); }
OptionCheck finite(double min, bool min_allowed, double max = INFINITY) {
  return check_of(OptionCheck::kFinite, min, max, min_allowed);
}
OptionCheck choices(std::vector<std::string> values) {
  OptionCheck c = check_of(OptionCheck::kChoices);
  c.choices = std::move(values);
  return c;
}

// The choices of the options that nn parses into enums, from the enums' names.
std::vector<std::string> translator_variant_names() {
  using V = nn::TranslatorVariant;
  std::vector<std::string> names;
  for (V v : {V::k1x1, V::k3x3, V::k5x5, V::k3x3_nonlinear}) names.push_back(nn::to_string(v));
  return names;
}
std::vector<std::string> resample_rule_names() {
  return {nn::to_string(nn::ResampleRule::reference), nn::to_string(nn::ResampleRule::paper)};
}

// --oracle's choices: every oracle make_oracle builds (a cache may hold any of them).
std::vector<std::string> oracle_choice_names() { return oracle::oracle_names(); }

std::vector<TrainOptionInfo> make_table() {
  return {
#define AUXFT_TRAIN_OPTION(member, type, default_value, cli, cli_kind, yaml, yaml_order, yaml_prefix, flags, \
                           check, help)                                                                     \
  {#member, &TrainOptions::member, cli, CliKind::cli_kind, yaml, yaml_order, yaml_prefix, flags, check, help},
#include "train/train_options.def"
#undef AUXFT_TRAIN_OPTION
  };
}

// The options args.yaml records, in its order.
const std::vector<const TrainOptionInfo*>& args_yaml_options() {
  static const std::vector<const TrainOptionInfo*> sorted = [] {
    std::vector<const TrainOptionInfo*> v;
    for (const TrainOptionInfo& info : train_option_table())
      if (info.yaml) v.push_back(&info);
    std::sort(v.begin(), v.end(), [](auto* a, auto* b) { return a->yaml_order < b->yaml_order; });
    return v;
  }();
  return sorted;
}

// The shortest text that reads back to v ("0.7", not "0.69999999999999996";
// %g-style: "0.0001", "1e-05").
std::string shortest(double v) {
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, v, std::chars_format::general);
  return std::string(buf, res.ptr);
}

// "a, b or c".
std::string one_of(const std::vector<std::string>& values) {
  std::string s;
  for (size_t i = 0; i < values.size(); ++i) s += (i == 0 ? "" : i + 1 == values.size() ? " or " : ", ") + values[i];
  return s;
}

std::string joined(const std::vector<std::string>& values, const std::string& prefix, const char* sep) {
  std::string s;
  for (size_t i = 0; i < values.size(); ++i) s += (i ? sep : "") + prefix + values[i];
  return s;
}

// "model_scale" -> "model scale".
std::string spoken(const char* member) {
  std::string s = member;
  std::replace(s.begin(), s.end(), '_', ' ');
  return s;
}

void check_finite(const TrainOptionInfo& info, double v) {
  const OptionCheck& c = info.check;
  const bool above_min = c.min_allowed ? v >= c.min : v > c.min;
  if (std::isfinite(v) && above_min && v <= c.max) {
    if (v <= c.limit) return;
    throw std::invalid_argument("train: --" + std::string(info.cli) + " must be <= " + shortest(c.limit) + ", got " +
                                shortest(v));
  }
  const std::string want =
      std::isfinite(c.max) ? (c.min_allowed ? "in [" : "in (") + shortest(c.min) + ", " + shortest(c.max) + "]"
                           : std::string("a finite number ") + (c.min_allowed ? ">= " : "> ") + shortest(c.min);
  throw std::invalid_argument("train: --" + std::string(info.cli) + " must be " + want + ", got " + shortest(v));
}

int64_t integer_value(const TrainOptions& o, const TrainOptionInfo& info) {
  if (auto f = std::get_if<int64_t TrainOptions::*>(&info.field)) return o.**f;
  const uint64_t v = o.*std::get<uint64_t TrainOptions::*>(info.field);
  return v > static_cast<uint64_t>(std::numeric_limits<int64_t>::max()) ? -1 : static_cast<int64_t>(v);
}

void check_integer(const TrainOptionInfo& info, int64_t v) {
  const std::string why = integer_rule_error(info.check, v);
  if (!why.empty()) throw std::invalid_argument("train: --" + std::string(info.cli) + " " + std::to_string(v) + ": " + why);
}

// The rules that join options. A multiple of 32 fits every stride (8, 16,
// 32); the online oracle also needs whole 14-pixel patches.
void check_image_size(const TrainOptions& o) {
  const std::string size = "train: --imgsz " + std::to_string(o.imgsz) + ": ";
  const bool online_oracle = o.distill && o.oracle_cache.empty();
  if (online_oracle && o.imgsz % 224 != 0)
    throw std::invalid_argument(size + "with an oracle the size must be a multiple of 32 and 14 (224, 448, 672)");
  if (o.imgsz % 32 != 0)
    throw std::invalid_argument(size + "the size must be a multiple of 32, the largest YOLOv8 stride (e.g. " +
                                std::to_string(std::max<int64_t>(32, o.imgsz / 32 * 32)) + " or " +
                                std::to_string(o.imgsz / 32 * 32 + 32) + ")");
}

void check_choice(const TrainOptionInfo& info, const std::string& v) {
  const std::vector<std::string>& c = info.check.choices;
  if (std::find(c.begin(), c.end(), v) == c.end())
    throw std::invalid_argument("train: " + spoken(info.member) + " '" + v + "': expected " + one_of(c));
}

bool is_explicit(const TrainOptions& o, const std::string& cli) {
  return !o.explicit_options || o.explicit_options->count(cli) > 0;
}

// Two args.yaml values; paths also match when they name the same file.
bool same_arg(const std::string& a, const std::string& b, bool is_path) {
  if (a == b) return true;
  if (!is_path || a.empty() || b.empty()) return false;
  std::error_code ec;
  return fs::equivalent(a, b, ec) && !ec;
}

std::string shown(const std::string& v) { return v.empty() ? "''" : v; }

// A prefixed args.yaml value ("yolov8s") without its prefix ("s").
std::string without_prefix(const TrainOptionInfo& info, const std::string& v) {
  const std::string prefix = info.yaml_prefix;
  const std::string rest = v.rfind(prefix, 0) == 0 ? v.substr(prefix.size()) : "";
  const std::vector<std::string>& c = info.check.choices;
  if (rest.empty() || (!c.empty() && std::find(c.begin(), c.end(), rest) == c.end()))
    throw std::runtime_error(std::string(info.yaml) + " '" + v + "' is not " + joined(c, prefix, "/"));
  return rest;
}

// One option's args.yaml value over `o`'s (a key an older args.yaml lacks keeps it).
void read_option(const YAML::Node& y, const TrainOptionInfo& info, TrainOptions& o) {
  const YAML::Node v = y[info.yaml];
  if (!v) return;
  std::visit(
      [&](auto field) {
        using T = std::remove_reference_t<decltype(o.*field)>;
        T value = v.as<T>();
        if constexpr (std::is_same_v<T, std::string>) {
          if (*info.yaml_prefix) {
            if (value.empty()) return;  // as an absent key
            value = without_prefix(info, value);
          }
        }
        o.*field = value;
      },
      info.field);
}

// The run's options from its args.yaml, over `base`.
TrainOptions options_from_args(const YAML::Node& y, const std::string& file, TrainOptions base) {
  try {
    for (const TrainOptionInfo* info : args_yaml_options())
      if (!info->has(kNotReadBack)) read_option(y, *info, base);
  } catch (const std::exception& e) {
    throw std::runtime_error(file + ": " + e.what());
  }
  return base;
}

// "--workers, --patience and --save-period", as the resume error names them.
std::string may_change_on_resume() {
  std::vector<std::string> names;
  for (const TrainOptionInfo& info : train_option_table())
    if (info.has(kMayChangeOnResume)) names.push_back("--" + std::string(info.cli));
  return joined(names, "", ", ");
}

}  // namespace

const std::vector<TrainOptionInfo>& train_option_table() {
  static const std::vector<TrainOptionInfo> table = make_table();
  return table;
}

std::string integer_rule_error(const OptionCheck& c, int64_t v) {
  const bool over_limit = std::isfinite(c.limit) && v > static_cast<int64_t>(c.limit);
  const std::string limit_rule = over_limit ? "must be <= " + std::to_string(static_cast<int64_t>(c.limit)) : "";
  switch (c.kind) {
    case OptionCheck::kPositive: return v >= 1 ? limit_rule : "must be >= 1";
    case OptionCheck::kAtLeast:
      return v >= static_cast<int64_t>(c.min) ? limit_rule : "must be >= " + shortest(c.min);
    case OptionCheck::kRange:
      return v >= static_cast<int64_t>(c.min) && v <= static_cast<int64_t>(c.max)
                 ? ""
                 : "must be in [" + shortest(c.min) + ", " + shortest(c.max) + "]";
    default: return "";
  }
}

void check_options(const TrainOptions& o) {
  for (const TrainOptionInfo& info : train_option_table()) {
    switch (info.check.kind) {
      case OptionCheck::kFinite: check_finite(info, o.*std::get<double TrainOptions::*>(info.field)); break;
      case OptionCheck::kChoices: check_choice(info, o.*std::get<std::string TrainOptions::*>(info.field)); break;
      case OptionCheck::kPositive:
      case OptionCheck::kAtLeast:
      case OptionCheck::kRange: check_integer(info, integer_value(o, info)); break;
      case OptionCheck::kThreadCount: {
        const std::string why = util::thread_count_error(integer_value(o, info));
        if (!why.empty()) throw std::invalid_argument("train: " + spoken(info.member) + " " + why);
        break;
      }
      case OptionCheck::kExistingFile:  // the CLI checks; the readers name a missing file (DataYaml, Checkpoint)
      case OptionCheck::kUnsigned:      // every uint64_t is one; the CLI refuses what does not parse as one
      case OptionCheck::kNone: break;
    }
  }
  check_image_size(o);
}

std::string run_dir_base(const TrainOptions& o) {
  return o.out.empty() ? (fs::path(o.project) / o.name).string() : o.out;
}

std::string args_yaml_text(const TrainOptions& o) {
  YAML::Emitter e;
  e << YAML::BeginMap;
  e << YAML::Key << "task" << YAML::Value << "detect" << YAML::Key << "mode" << YAML::Value << "train";
  for (const TrainOptionInfo* info : args_yaml_options()) {
    e << YAML::Key << info->yaml << YAML::Value;
    std::visit(
        [&](auto field) {
          using T = std::remove_cvref_t<decltype(o.*field)>;
          if constexpr (std::is_same_v<T, std::string>)
            e << (info->yaml_prefix + o.*field);
          else if constexpr (std::is_same_v<T, double>)
            e << shortest(o.*field);  // yaml-cpp writes 17 digits; the shortest form reads back the same
          else
            e << o.*field;
        },
        info->field);
  }
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

void write_args_yaml(const std::string& path, const TrainOptions& o) { util::write_file_atomic(path, args_yaml_text(o)); }

namespace {

// The run a --resume argument names: the directory, or the one above weights/.
fs::path run_of_resume_argument(const std::string& arg) {
  const fs::path p(arg);
  if (fs::is_directory(p)) return p;
  if (!fs::exists(p))
    throw std::runtime_error("train --resume " + arg + ": no such run directory or file");
  const fs::path weights = p.parent_path();
  if (weights.filename() != "weights")
    throw std::runtime_error("train --resume " + arg + ": a file must lie in a run's weights/ folder (e.g. "
                             "runs/detect/train/weights/last.safetensors); or name the run directory");
  return weights.parent_path().empty() ? fs::path(".") : weights.parent_path();
}

// As ultralytics' get_latest_run: the run under `project` whose resume state is newest.
fs::path newest_run_under(const fs::path& project) {
  fs::path best;
  fs::file_time_type best_time{};
  std::error_code ec;
  for (const fs::directory_entry& d : fs::directory_iterator(project, ec)) {
    const fs::path state = d.path() / "weights" / "last_state.safetensors";
    if (!fs::is_regular_file(state, ec)) continue;
    const fs::file_time_type t = fs::last_write_time(state, ec);
    if (!ec && (best.empty() || t > best_time)) best = d.path(), best_time = t;
  }
  if (best.empty())
    throw std::runtime_error("train --resume: no run with weights/last_state.safetensors under " + project.string() +
                             " (name one: --resume RUN_DIR)");
  return best;
}

// Whether the value given for info differs from the run's (saved, over given).
bool differs(const TrainOptionInfo& info, const TrainOptions& run, const TrainOptions& given) {
  return std::visit(
      [&](auto field) {
        using T = std::remove_cvref_t<decltype(given.*field)>;
        if constexpr (std::is_same_v<T, std::string>) return !same_arg(run.*field, given.*field, info.has(kPath));
        else return !(run.*field == given.*field);
      },
      info.field);
}

}  // namespace

std::string run_to_resume(const TrainOptions& given) {
  if (!given.resume_from.empty()) return run_of_resume_argument(given.resume_from).string();
  if (!given.out.empty()) return given.out;  // its default is "" (--project/--name)
  return newest_run_under(given.project).string();
}

TrainOptions resume_options(const TrainOptions& given_in) {
  TrainOptions given = given_in;
  given.out = run_to_resume(given_in);
  const std::string file = (fs::path(given.out) / "args.yaml").string();
  if (!fs::exists(file))
    throw std::runtime_error("train --resume: " + file + " missing: " + given.out +
                             " is not a run directory, or its run stopped before saving anything (start it again "
                             "without --resume)");
  YAML::Node saved;
  try {
    saved = YAML::LoadFile(file);
  } catch (const YAML::Exception& e) {
    throw std::runtime_error(file + ": " + e.what());
  }
  const TrainOptions run = options_from_args(saved, file, given);
  const YAML::Node now = YAML::Load(args_yaml_text(given));
  std::string diffs;
  for (const TrainOptionInfo* info : args_yaml_options()) {
    if (info->has(kNotReadBack) || info->has(kMayChangeOnResume) || !is_explicit(given, info->cli) ||
        !saved[info->yaml] || !differs(*info, run, given))
      continue;
    diffs += "\n  --" + std::string(info->cli) + ": " + shown(saved[info->yaml].Scalar()) + " -> " +
             shown(now[info->yaml].Scalar());
  }
  if (!diffs.empty())
    throw std::runtime_error("train --resume " + given.out + ": these options differ from its args.yaml (" + file +
                             ") and would change the training (--option: args.yaml value -> given value):" + diffs +
                             "\nDrop them to continue the run as it was (only " + may_change_on_resume() +
                             " may change on resume), or start a new run from its weights (--weights " +
                             (fs::path(given.out) / "weights" / "last.safetensors").string() + ").");
  TrainOptions r = run;
  for (const TrainOptionInfo& info : train_option_table())
    if (info.has(kMayChangeOnResume) && is_explicit(given, info.cli))
      std::visit([&](auto field) { r.*field = given.*field; }, info.field);
  return r;
}

}  // namespace auxft::train
