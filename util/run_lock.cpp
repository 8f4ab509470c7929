#include "util/run_lock.h"

#include "util/write_error.h"

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <string>

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

namespace auxft::util {

namespace fs = std::filesystem;

namespace {

// The pid the holder wrote ("unknown" while it has not yet written it).
std::string holder_pid(int fd) {
  char buf[32] = {};
  const ssize_t n = ::pread(fd, buf, sizeof buf - 1, 0);
  std::string s = n > 0 ? std::string(buf, static_cast<size_t>(n)) : std::string();
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ')) s.pop_back();
  return s.empty() ? "unknown" : s;
}

[[noreturn]] void fail(const fs::path& file, const char* step) {
  throw std::runtime_error("cannot " + std::string(step) + " lock file " + file.string() + ": " + std::strerror(errno));
}

// Creating or writing the lock file is the folder's first write: worded as
// every failed write ("read-only file system writing <dir>/.auxft.lock").
[[noreturn]] void fail_write(const fs::path& file) { throw std::runtime_error(write_error_message(file, errno)); }

// Writes "<pid>\n" through its own descriptor, closed at once: the lock is
// held through a read-only one (flock needs no write access), so a running
// holder keeps no file open for writing and its disk can still be remounted
// read-only under it (the disk-full tests do; the next write then fails by name).
void write_pid(const fs::path& file) {
  const int fd = ::open(file.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd < 0) fail_write(file);
  const std::string pid = std::to_string(::getpid()) + "\n";
  const bool ok = ::ftruncate(fd, 0) == 0 && ::pwrite(fd, pid.data(), pid.size(), 0) == static_cast<ssize_t>(pid.size());
  const int err = errno;
  if (::close(fd) != 0 || !ok) {
    errno = ok ? errno : err;
    fail_write(file);
  }
}

}  // namespace

RunLock RunLock::acquire(const fs::path& dir, const std::string& what) {
  const fs::path file = dir / kRunLockName;
  // Created (or opened) for writing first: a read-only or full disk fails here, by name.
  const int created = ::open(file.c_str(), O_WRONLY | O_CREAT | O_CLOEXEC, 0644);
  if (created < 0) fail_write(file);
  ::close(created);
  // O_CLOEXEC: a child exec'd by the holder must not keep the lock alive.
  const int fd = ::open(file.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(file, "open");
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    const std::string pid = err == EWOULDBLOCK ? holder_pid(fd) : "";
    ::close(fd);
    errno = err;
    if (err != EWOULDBLOCK) fail(file, "lock");
    throw std::runtime_error(what + " " + dir.string() + " is in use by pid " + pid + " (lock file " + file.string() +
                             ")");
  }
  try {
    write_pid(file);
  } catch (...) {
    ::close(fd);
    throw;
  }
  return RunLock(fd, file);
}

RunLock& RunLock::operator=(RunLock&& other) noexcept {
  if (this != &other) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = other.fd_;
    file_ = std::move(other.file_);
    other.fd_ = -1;
  }
  return *this;
}

RunLock::~RunLock() {
  if (fd_ >= 0) ::close(fd_);  // closing the last descriptor releases the flock
}

}  // namespace auxft::util
