#include "util/atomic_file.h"

#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>
#include <system_error>

#include <signal.h>
#include <unistd.h>

namespace auxft::util {

namespace fs = std::filesystem;

namespace {

// The Nth rename to kill at, read once; 0 = off.
int64_t kill_at_rename() {
  static const int64_t n = [] {
    const char* s = std::getenv("AUXFT_FAULT_KILL_AT_RENAME");
    if (!s || !*s) return int64_t{0};
    char* end = nullptr;
    const long long v = std::strtoll(s, &end, 10);
    return (end && *end == '\0' && v > 0) ? static_cast<int64_t>(v) : int64_t{0};
  }();
  return n;
}

void fault_point_before_rename() {
  static int64_t renames = 0;  // writers commit from one thread at a time per file; a rare race only shifts N
  const int64_t n = kill_at_rename();
  if (n > 0 && ++renames == n) ::raise(SIGKILL);
}

}  // namespace

fs::path temp_path_for(const fs::path& path) {
  // Built with append: GCC 12 warns falsely (-Wrestrict) on string + literal + string.
  std::string name = path.string();
  name.append(".tmp.").append(std::to_string(::getpid()));
  return fs::path(name);
}

void commit_file(const fs::path& tmp, const fs::path& path) {
  fault_point_before_rename();
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    std::error_code ignore;
    fs::remove(tmp, ignore);
    throw std::runtime_error("cannot rename " + tmp.string() + " to " + path.string() + ": " + ec.message());
  }
}

void write_file_atomic(const fs::path& path, std::string_view bytes) {
  if (path.has_parent_path()) fs::create_directories(path.parent_path());
  const fs::path tmp = temp_path_for(path);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw std::runtime_error("cannot create " + tmp.string());
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.flush();
    if (!out) {
      out.close();
      std::error_code ec;
      fs::remove(tmp, ec);
      throw std::runtime_error("write failed (disk full?): " + path.string());
    }
  }
  commit_file(tmp, path);
}

namespace {

bool holds_exactly(const fs::path& path, std::string_view bytes) {
  std::error_code ec;
  const auto size = fs::file_size(path, ec);
  if (ec || size != bytes.size()) return false;
  std::ifstream in(path, std::ios::binary);
  std::string buf(bytes.size(), '\0');
  in.read(buf.data(), static_cast<std::streamsize>(buf.size()));
  return in.gcount() == static_cast<std::streamsize>(buf.size()) && buf == bytes;
}

}  // namespace

bool write_file_if_changed(const fs::path& path, std::string_view bytes) {
  if (holds_exactly(path, bytes)) return false;
  write_file_atomic(path, bytes);
  return true;
}

bool parse_temp_name(const std::string& filename, int64_t* pid) {
  const size_t at = filename.rfind(".tmp.");
  if (at == std::string::npos || at + 5 >= filename.size()) return false;
  // "<pid>" or "<pid>.<counter>" (the form older data/files.cpp writers left).
  int64_t v = 0;
  size_t i = at + 5;
  for (; i < filename.size() && filename[i] != '.'; ++i) {
    const char c = filename[i];
    if (c < '0' || c > '9' || v > (int64_t{1} << 40)) return false;
    v = v * 10 + (c - '0');
  }
  if (i == at + 5) return false;
  if (i < filename.size()) {  // the counter
    if (i + 1 == filename.size()) return false;
    for (size_t j = i + 1; j < filename.size(); ++j)
      if (filename[j] < '0' || filename[j] > '9') return false;
  }
  if (pid) *pid = v;
  return true;
}

int remove_stale_temp_files(const fs::path& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  int removed = 0;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    int64_t pid = 0;
    if (!parse_temp_name(it->path().filename().string(), &pid)) continue;
    if (!it->is_regular_file(ec)) continue;
    // A live writer (another process, or this one) keeps its temp file.
    const bool alive = pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM);
    if (alive) continue;
    std::error_code rm;
    if (fs::remove(it->path(), rm)) ++removed;
  }
  return removed;
}

}  // namespace auxft::util
