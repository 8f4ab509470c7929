// apps/last_resort.h: the command name in the last-resort messages.
#include "apps/last_resort.h"

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <new>

namespace auxft::apps {
namespace {

// Fixed storage: the terminate handler must not allocate (it may run because
// memory ran out).
char g_command[256] = "auxft";

[[noreturn]] void on_terminate() {
  const char* what = "no active exception";
  if (std::exception_ptr e = std::current_exception()) {
    try {
      std::rethrow_exception(e);
    } catch (const std::bad_alloc&) {
      what = "out of memory";
    } catch (const std::exception& x) {
      what = x.what();
    } catch (...) {
      what = "unknown exception";
    }
  }
  std::fprintf(stderr, "%s: internal error: terminate called (%s)\n", g_command, what);
  std::fflush(stderr);
  std::_Exit(70);  // EX_SOFTWARE: no core dump, no abort message
}

}  // namespace

std::string command_name(const CLI::App& app, const std::vector<std::string>& args) {
  std::string name = "auxft";
  const CLI::App* current = &app;
  for (const std::string& arg : args) {
    const CLI::App* next = nullptr;
    for (const CLI::App* sub : current->get_subcommands([](const CLI::App*) { return true; }))
      if (sub->check_name(arg)) next = sub;
    if (!next) continue;
    name += " " + next->get_name();
    current = next;
  }
  return name;
}

void install_last_resort_handler(const std::string& command) {
  std::snprintf(g_command, sizeof g_command, "%s", command.c_str());
  std::set_terminate(on_terminate);
}

std::string out_of_memory_message(const std::string& command) {
  return command +
         ": out of memory (an allocation failed; the inputs or options ask for more memory than this machine has: "
         "try a smaller --imgsz or --batch, or fewer --workers)";
}

}  // namespace auxft::apps
