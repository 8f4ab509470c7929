// An exclusive lock on an output folder (a training run, an oracle cache, an
// import), so two processes never write one folder at once: flock(2) on
// "<dir>/.auxft.lock", which holds the owner's pid for the refusal message.
// The kernel drops a flock when its process exits or is killed, so a lock
// file left by a killed run never blocks the next one: only a live holder
// does. The file itself stays (removing it would race with a new holder).
#pragma once

#include <filesystem>
#include <string>

namespace auxft::util {

inline constexpr const char* kRunLockName = ".auxft.lock";

class RunLock {
 public:
  // Locks `dir` (which must exist) without waiting. When another process holds
  // it, throws std::runtime_error "<what> <dir> is in use by pid <P> (lock file
  // <dir>/.auxft.lock)"; `what` names the folder's role ("run dir", "oracle
  // cache", "output folder"). A lock file that cannot be created or written
  // (a read-only or full disk) throws util/write_error.h's "<errno text>
  // writing <dir>/.auxft.lock"; a failed flock names the lock file too.
  static RunLock acquire(const std::filesystem::path& dir, const std::string& what);

  RunLock(RunLock&& other) noexcept : fd_(other.fd_), file_(std::move(other.file_)) { other.fd_ = -1; }
  RunLock& operator=(RunLock&& other) noexcept;
  RunLock(const RunLock&) = delete;
  RunLock& operator=(const RunLock&) = delete;
  ~RunLock();  // releases the lock

  const std::filesystem::path& file() const { return file_; }

 private:
  RunLock(int fd, std::filesystem::path file) : fd_(fd), file_(std::move(file)) {}
  int fd_ = -1;
  std::filesystem::path file_;
};

}  // namespace auxft::util
