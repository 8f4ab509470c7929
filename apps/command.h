// Subcommands of the `auxft` CLI register themselves here; apps/main.cpp
// builds the CLI11 app from the registry. One file per command group
// (cmd_detect.cpp, cmd_data.cpp, ...) keeps the CLI layout telling.
#pragma once

#include <CLI/CLI.hpp>

#include <functional>
#include <string>
#include <vector>

namespace auxft::apps {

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
