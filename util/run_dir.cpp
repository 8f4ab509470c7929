#include "util/run_dir.h"

#include <stdexcept>
#include <string>
#include <system_error>

#include "util/write_error.h"

namespace auxft::util {

namespace fs = std::filesystem;

fs::path increment_run_dir(const fs::path& base, bool exist_ok) {
  if (exist_ok || !fs::exists(base)) return base;
  for (int i = 2; i < 100000; ++i) {
    fs::path p = base.parent_path() / (base.filename().string() + std::to_string(i));
    if (!fs::exists(p)) return p;
  }
  throw std::runtime_error("run dir: no free name after " + base.string());
}

void create_output_folder(const fs::path& dir) {
  std::error_code ec;
  fs::create_directories(dir, ec);  // the throwing overload says "filesystem error: cannot create directories: ..."
  if (ec) throw std::runtime_error(write_error_message(dir, ec.value()));
}

}  // namespace auxft::util
