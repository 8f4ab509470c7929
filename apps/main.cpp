// auxft: train, detect, personalize and evaluate YOLOv8 + AuXFT models.
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <cstdio>
#include <exception>
#include <new>
#include <string>
#include <vector>

#include "apps/command.h"
#include "apps/help_formatter.h"
#include "apps/kv_args.h"
#include "apps/last_resort.h"
#include "dist/process_group.h"

namespace auxft::apps {

std::vector<RegisteredCommand>& command_registry() {
  static std::vector<RegisteredCommand> registry;
  return registry;
}

CommandRegistrar::CommandRegistrar(const char* name, CommandSetup setup) {
  command_registry().push_back({name, std::move(setup)});
}

}  // namespace auxft::apps

int main(int argc, char** argv) {
  // libgomp reads OMP_WAIT_POLICY when it loads, before main. Its default
  // spins idle threads between parallel regions, which on a 2-core machine
  // shared with the data-loader threads costs 3-5x in wall time (measured on
  // a training step). Unless the user chose, re-run ourselves with PASSIVE.
  if (!std::getenv("OMP_WAIT_POLICY")) {
    setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    execv("/proc/self/exe", argv);  // returns only on failure: then carry on as we are
  }
  try {
    auxft::dist::init(&argc, &argv);  // MPI under mpirun (docs/distributed.md); nothing otherwise
  } catch (const std::exception& e) {
    std::fprintf(stderr, "auxft: error: %s\n", e.what());
    return 1;
  }
  CLI::App app{"auxft: personalizable YOLOv8 detectors with auxiliary feature translation (AuXFT)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "auxft 0.1.0");
  app.formatter(std::make_shared<auxft::apps::HelpFormatter>());  // subcommands made below inherit it
  auto& reg = auxft::apps::command_registry();
  std::sort(reg.begin(), reg.end(), [](auto& a, auto& b) { return a.name < b.name; });
  for (auto& cmd : reg) cmd.setup(app);
  app.get_subcommand("detect")->alias("predict");  // ultralytics' name for it (`yolo predict`)
  const std::vector<std::string> given(argv + 1, argv + argc);
  const std::string command = auxft::apps::command_name(app, given);
  auxft::apps::install_last_resort_handler(command);  // std::terminate prints the command, exits 70
  try {
    // ultralytics' key=value form (apps/kv_args.h); CLI11 parses a reversed vector.
    std::vector<std::string> args = auxft::apps::rewrite_key_value_args(app, given);
    std::reverse(args.begin(), args.end());
    app.name(argv[0]);  // as parse(argc, argv) names it in the usage line
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "%s\n", auxft::apps::out_of_memory_message(command).c_str());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "auxft: error: %s\n", e.what());  // the messages name their input (issue 15)
    return 1;
  } catch (...) {
    std::fprintf(stderr, "%s: internal error: unknown exception\n", command.c_str());
    return 1;
  }
  return 0;
}
