// The auxft CLI started as a child process without waiting (tests/apps/cli_run.h
// waits): for the kill tests (SIGKILL after a delay) and the concurrency
// tests (two commands at once). Output goes to a log file of the caller's.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

namespace auxft::testing {

struct CliChild {
  pid_t pid = -1;
  std::filesystem::path log;
};

inline CliChild start_cli(const std::vector<std::string>& args, const std::filesystem::path& log,
                          const std::vector<std::string>& env = {}) {
  std::vector<std::string> argv_s{AUXFT_CLI_EXE};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  const pid_t pid = ::fork();
  if (pid == 0) {
    for (const std::string& kv : env) ::putenv(const_cast<char*>(kv.c_str()));  // lives until exec
    std::vector<char*> argv;
    for (auto& a : argv_s) argv.push_back(a.data());
    argv.push_back(nullptr);
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return {pid, log};
}

// The wait status of a child (blocking).
inline int wait_child(const CliChild& c) {
  int status = 0;
  ::waitpid(c.pid, &status, 0);
  return status;
}

inline std::string read_log(const std::filesystem::path& log) {
  std::ifstream in(log);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace auxft::testing
