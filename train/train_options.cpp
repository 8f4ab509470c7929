#include "train/train_options.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <stdexcept>

#include "nn/translator.h"
#include "oracle/oracle.h"
#include "util/atomic_file.h"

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

std::string g17(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

std::string shortest(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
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
  if (std::isfinite(v) && above_min && v <= c.max) return;
  const std::string want =
      std::isfinite(c.max) ? (c.min_allowed ? "in [" : "in (") + shortest(c.min) + ", " + shortest(c.max) + "]"
                           : std::string("a finite number ") + (c.min_allowed ? ">= " : "> ") + shortest(c.min);
  throw std::invalid_argument("train: --" + std::string(info.cli) + " must be " + want + ", got " + g17(v));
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

// "--workers", as the resume error names them.
std::string may_change_on_resume() {
  std::vector<std::string> names;
  for (const TrainOptionInfo& info : train_option_table())
    if (info.has(kMayChangeOnResume)) names.push_back(info.cli);
  return joined(names, "--", " and ");
}

}  // namespace

const std::vector<TrainOptionInfo>& train_option_table() {
  static const std::vector<TrainOptionInfo> table = make_table();
  return table;
}

void check_options(const TrainOptions& o) {
  for (const TrainOptionInfo& info : train_option_table()) {
    if (info.check.kind == OptionCheck::kFinite) check_finite(info, o.*std::get<double TrainOptions::*>(info.field));
    if (info.check.kind == OptionCheck::kChoices)
      check_choice(info, o.*std::get<std::string TrainOptions::*>(info.field));
  }
}

std::string args_yaml_text(const TrainOptions& o) {
  YAML::Emitter e;
  e << YAML::BeginMap;
  e << YAML::Key << "task" << YAML::Value << "detect" << YAML::Key << "mode" << YAML::Value << "train";
  for (const TrainOptionInfo* info : args_yaml_options()) {
    e << YAML::Key << info->yaml << YAML::Value;
    std::visit(
        [&](auto field) {
          if constexpr (std::is_same_v<std::remove_cvref_t<decltype(o.*field)>, std::string>)
            e << (info->yaml_prefix + o.*field);
          else
            e << o.*field;
        },
        info->field);
  }
  e << YAML::EndMap;
  return std::string(e.c_str()) + "\n";
}

void write_args_yaml(const std::string& path, const TrainOptions& o) { util::write_file_atomic(path, args_yaml_text(o)); }

TrainOptions resume_options(const TrainOptions& given) {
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
  const YAML::Node now = YAML::Load(args_yaml_text(given));
  std::string diffs;
  for (const TrainOptionInfo* info : args_yaml_options()) {
    if (info->has(kNotReadBack) || info->has(kMayChangeOnResume) || !is_explicit(given, info->cli) ||
        !saved[info->yaml])
      continue;
    const std::string was = saved[info->yaml].Scalar(), is = now[info->yaml].Scalar();
    if (!same_arg(was, is, info->has(kPath)))
      diffs += "\n  --" + std::string(info->cli) + ": the run has " + info->yaml + " " + shown(was) + ", now " + shown(is);
  }
  if (!diffs.empty())
    throw std::runtime_error("train --resume: " + given.out + " continues with the options of " + file +
                             ", but these differ:" + diffs +
                             "\nOnly " + may_change_on_resume() + " may change on resume; to change the others start a new run (e.g. "
                             "--weights <run>/weights/last.safetensors).");
  TrainOptions r = options_from_args(saved, file, given);
  for (const TrainOptionInfo& info : train_option_table())
    if (info.has(kMayChangeOnResume) && is_explicit(given, info.cli))
      std::visit([&](auto field) { r.*field = given.*field; }, info.field);
  return r;
}

}  // namespace auxft::train
