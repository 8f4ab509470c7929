// The auxft CLI (AUXFT_CLI_EXE) run as a child process, for the tests in
// tests/apps/: stdout and stderr captured together through a file in `dir`.
#pragma once

#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace auxft::testing {

struct CliRun {
  bool signalled = false;
  int signal = 0, code = -1;  // code -1: killed by a signal
  std::string output;         // stdout and stderr together
};

inline CliRun run_cli(const std::vector<std::string>& args, const std::filesystem::path& dir) {
  const std::filesystem::path log = dir / "cli_output.txt";
  std::vector<std::string> argv_s{AUXFT_CLI_EXE};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  int status = 0;
  ::waitpid(pid, &status, 0);
  CliRun r;
  r.signalled = WIFSIGNALED(status);
  r.signal = r.signalled ? WTERMSIG(status) : 0;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(log);
  r.output.assign(std::istreambuf_iterator<char>(in), {});
  return r;
}

}  // namespace auxft::testing
