// The last-resort error handling of the auxft CLI (issue 15): whatever goes
// wrong, the user gets one line naming the command, never a bare
// "terminate called ..." or an abort.
//   out of memory   -> "auxft detect: out of memory (...)"
//   a non-std throw -> "auxft detect: internal error: unknown exception"
//   std::terminate  -> "auxft detect: internal error: terminate called (<what>)", exit 70
// (an exception escaping a thread or an OpenMP region reaches std::terminate).
#pragma once

#include <CLI/CLI.hpp>

#include <string>
#include <vector>

namespace auxft::apps {

// "auxft personalize enroll": the program name and the subcommands named in
// args (the command line without argv[0]), as far as they name subcommands of app.
std::string command_name(const CLI::App& app, const std::vector<std::string>& args);

// Sets the name the handlers print and installs the std::terminate handler.
void install_last_resort_handler(const std::string& command);

// The line for an out-of-memory failure of command.
std::string out_of_memory_message(const std::string& command);

}  // namespace auxft::apps
