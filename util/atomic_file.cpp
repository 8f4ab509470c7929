#include "util/atomic_file.h"

#include "util/write_error.h"

#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <string>
#include <system_error>

#include <fcntl.h>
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

namespace {

SyncTrace sync_trace = nullptr;

void trace(const char* step, const fs::path& p) {
  if (sync_trace) sync_trace(step, p);
}

// fsync(2) of a file or folder by name; errno on failure (0 = done).
int fsync_path(const fs::path& p, int flags) {
  const int fd = ::open(p.c_str(), flags | O_CLOEXEC);
  if (fd < 0) return errno;
  const int rc = ::fsync(fd) == 0 ? 0 : errno;
  ::close(fd);
  return rc;
}

}  // namespace

void set_sync_trace(SyncTrace t) { sync_trace = t; }

void commit_file(const fs::path& tmp, const fs::path& path, Sync sync) {
  if (sync == Sync::durable) {
    // The data first: a rename that reaches the disk before the bytes would
    // leave the final name on an empty or torn file after a power loss.
    trace("fsync-file", tmp);
    if (const int err = fsync_path(tmp, O_RDONLY); err != 0) {
      ::unlink(tmp.c_str());
      throw std::runtime_error(write_error_message(path, err));
    }
  }
  fault_point_before_rename();
  std::error_code ec;
  trace("rename", path);
  fs::rename(tmp, path, ec);
  if (ec) {
    std::error_code ignore;
    fs::remove(tmp, ignore);
    throw std::runtime_error("cannot rename " + tmp.string() + " to " + path.string() + ": " + ec.message());
  }
  if (sync == Sync::durable) {
    // The rename is an entry of the folder: it is on disk once the folder is.
    const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
    trace("fsync-dir", dir);
    if (const int err = fsync_path(dir, O_RDONLY | O_DIRECTORY); err != 0)
      throw std::runtime_error(write_error_message(path, err) + " (fsync of folder " + dir.string() + ")");
  }
}

namespace {

// Creates the folders above `path`; a failure (read-only or full disk) names `path`.
void create_parent_folders(const fs::path& path) {
  if (!path.has_parent_path()) return;
  std::error_code ec;
  fs::create_directories(path.parent_path(), ec);
  if (ec) throw std::runtime_error(write_error_message(path, ec.value()));
}

// write(2) until done; false with errno set on a failure (ENOSPC, EIO, ...).
bool write_all(int fd, std::string_view bytes) {
  while (!bytes.empty()) {
    const ssize_t w = ::write(fd, bytes.data(), bytes.size());
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      if (w == 0) errno = ENOSPC;
      return false;
    }
    bytes.remove_prefix(static_cast<size_t>(w));
  }
  return true;
}

}  // namespace

void write_file_atomic(const fs::path& path, std::string_view bytes) {
  write_file_atomic_parts(path, std::span<const std::string_view>(&bytes, 1));
}

void write_file_atomic_parts(const fs::path& path, std::span<const std::string_view> parts, Sync sync) {
  create_parent_folders(path);
  const fs::path tmp = temp_path_for(path);
  const int fd = ::open(tmp.c_str(), O_CREAT | O_TRUNC | O_WRONLY | O_CLOEXEC, 0644);
  if (fd < 0) throw std::runtime_error(write_error_message(path, errno));
  int err = 0;
  for (std::string_view part : parts)
    if (!write_all(fd, part)) {
      err = errno;
      break;
    }
  // close(2) reports a deferred write error too (NFS, quotas): checked like write's.
  if (::close(fd) != 0 && err == 0) err = errno;
  if (err != 0) {
    ::unlink(tmp.c_str());  // nothing half-written stays behind
    throw std::runtime_error(write_error_message(path, err));
  }
  commit_file(tmp, path, sync);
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
  write_file_atomic_parts(path, std::span<const std::string_view>(&bytes, 1), Sync::rename_only);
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

namespace {

// The temp files in `dir` whose name starts with `prefix` ("" = all) and
// whose writer is gone are removed; returns how many.
int remove_stale_temps_in(const fs::path& dir, const std::string& prefix) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  int removed = 0;
  for (fs::directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec)) {
    int64_t pid = 0;
    const std::string name = it->path().filename().string();
    if (name.compare(0, prefix.size(), prefix) != 0 || !parse_temp_name(name, &pid)) continue;
    if (!it->is_regular_file(ec)) continue;
    // A live writer (another process, or this one) keeps its temp file.
    const bool alive = pid > 0 && (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM);
    if (alive) continue;
    std::error_code rm;
    if (fs::remove(it->path(), rm)) ++removed;
  }
  return removed;
}

}  // namespace

int remove_stale_temp_files(const fs::path& dir) { return remove_stale_temps_in(dir, ""); }

int remove_stale_temp_files_of(const fs::path& path) {
  const fs::path dir = path.has_parent_path() ? path.parent_path() : fs::path(".");
  return remove_stale_temps_in(dir, path.filename().string() + ".tmp.");
}

}  // namespace auxft::util
