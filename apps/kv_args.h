// ultralytics-style `key=value` arguments (`auxft train data=x.yaml epochs=3
// imgsz=224`) rewritten into the `--key=value` form CLI11 parses, one step
// before parsing (apps/main.cpp):
//   key=value    -> --key=value     (an '_' in key reads as '-': oracle_cache=)
//   flag=false   -> --no-flag       when only --no-flag exists (distill=false)
//   flag=true    -> (nothing)       when only --no-flag exists: the default
//   unknown=1    -> --unknown=1     so CLI11 refuses it as any unknown option
// Left alone: options and their values (`--data a=b.yaml`), subcommand names,
// and any token that names an existing file or is not identifier=... shaped.
#pragma once

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

namespace auxft::apps {

// args: the command line without the program name; app: set up, not parsed.
std::vector<std::string> rewrite_key_value_args(const CLI::App& app, const std::vector<std::string>& args);

}  // namespace auxft::apps
