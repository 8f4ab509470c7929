// Test folders removed when the test process exits: ctest starts one process
// per test and the disk is shared, so no fixture may outlive its process.
// Only the process that registered a folder removes it, so a fork()ed child
// that exits normally never deletes its parent's folders.
#pragma once

#include <unistd.h>

#include <filesystem>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

namespace auxft::testing {

inline void remove_at_exit(const std::filesystem::path& dir) {
  struct Registry {
    pid_t owner = ::getpid();
    std::vector<std::filesystem::path> dirs;
    ~Registry() {
      if (::getpid() != owner) return;
      for (const auto& d : dirs) {
        std::error_code ec;
        std::filesystem::remove_all(d, ec);
      }
    }
  };
  static Registry registry;
  registry.dirs.push_back(dir);
}

// <temp>/<name>_<pid>: one folder per test process for the files a test
// writes, created on first use and removed when the process exits (fixed
// names in /tmp collide between parallel ctest processes and stay behind).
inline std::filesystem::path process_temp_dir(const std::string& name) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  std::error_code ec;
  if (!std::filesystem::exists(dir, ec)) {
    std::filesystem::create_directories(dir);
    remove_at_exit(dir);
  }
  return dir;
}

// <temp>/<name>_<pid>, emptied now (a fresh folder for one test) and removed
// when the process exits.
inline std::filesystem::path fresh_process_temp_dir(const std::string& name) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  remove_at_exit(dir);
  return dir;
}

}  // namespace auxft::testing
