#include "tests/support/reference.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <stdexcept>

namespace auxft::testing {

namespace fs = std::filesystem;

std::string reference_dir(const std::string& script, const std::string& args) {
  const fs::path src = fs::path(AUXFT_SOURCE_DIR) / script;
  std::ifstream f(src, std::ios::binary);
  if (!f) throw std::runtime_error("reference script not found: " + src.string());
  std::stringstream ss;
  ss << f.rdbuf();
  const size_t key = std::hash<std::string>{}(ss.str() + "\n" + args);
  const fs::path cache = fs::path(AUXFT_REFERENCE_CACHE) / (src.stem().string() + "-" + std::to_string(key));
  if (fs::exists(cache / ".complete")) return cache.string();
  fs::create_directories(cache.parent_path());
  const fs::path work = cache.string() + ".tmp" + std::to_string(::getpid());
  fs::remove_all(work);
  fs::create_directories(work);
  const std::string cmd = std::string(AUXFT_PYTHON) + " " + src.string() + " " + work.string() + " " + args;
  if (std::system(cmd.c_str()) != 0) {
    fs::remove_all(work);
    throw std::runtime_error("reference script failed: " + cmd);
  }
  std::ofstream(work / ".complete") << "ok\n";
  std::error_code ec;
  fs::rename(work, cache, ec);  // another process may have won the race: then use its copy
  if (ec) fs::remove_all(work);
  return cache.string();
}

}  // namespace auxft::testing
