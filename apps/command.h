// Subcommands of the `auxft` CLI register themselves here; apps/main.cpp
// builds the CLI11 app from the registry. One file per command group
// (cmd_detect.cpp, cmd_data.cpp, ...) keeps the CLI layout telling.
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <string>
#include <vector>

#include "util/parse.h"
#include "util/threads.h"

namespace auxft::apps {

// The check of every --threads / --workers option: an integer between 0 and
// util::kMaxThreads. Out of range is a CLI11 ValidationError (exit code 105):
//   "--threads: 100000 is out of range: must be between 0 and 256"
inline const CLI::Validator ThreadCount(
    [](std::string& text) { return util::thread_count_error(std::string_view(text)); },
    "0.." + std::to_string(util::kMaxThreads), "THREADS");

// setup adds a subcommand (with its options and callback) to the root app.
using CommandSetup = std::function<void(CLI::App& root)>;

struct CommandRegistrar {
  CommandRegistrar(const char* name, CommandSetup setup);
};

struct RegisteredCommand {
  std::string name;
  CommandSetup setup;
};
std::vector<RegisteredCommand>& command_registry();

}  // namespace auxft::apps

#define AUXFT_REGISTER_COMMAND(name, fn) \
  static ::auxft::apps::CommandRegistrar auxft_command_##name(#name, fn)
