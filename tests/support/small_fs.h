// Small and read-only filesystems for the disk-full tests (issue 15 item 5):
// a tmpfs of N KiB mounted at a fresh folder, unmounted (and the folder
// removed) in the destructor, even when the test fails. Mounting needs root or
// CAP_SYS_ADMIN (CI runs as root); where it fails, mounted() is false and
// why() says so, and the test must GTEST_SKIP with it (AUXFT_REQUIRE_SMALL_FS).
// chmod 0555 does not stop root, so "read-only" is a real `remount,ro`.
#pragma once

#include <fcntl.h>
#include <sys/mount.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <system_error>
#include <vector>

namespace auxft::testing {

class SmallFs {
 public:
  // A tmpfs of `kib` KiB at <temp>/<name>_<pid>_<n>.
  SmallFs(const std::string& name, int64_t kib) : kib_(kib) {
    static int counter = 0;
    dir_ = std::filesystem::temp_directory_path() /
           (name + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    std::error_code ec;
    std::filesystem::create_directories(dir_, ec);
    if (ec) {
      why_ = "cannot create the mount point " + dir_.string() + ": " + ec.message();
      return;
    }
    if (::mount("tmpfs", dir_.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, options().c_str()) != 0) {
      why_ = "cannot mount a tmpfs at " + dir_.string() + " (" + std::strerror(errno) +
             "): the disk-full tests need root or CAP_SYS_ADMIN, as CI has";
      return;
    }
    mounted_ = true;
  }
  ~SmallFs() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);  // lazy: an open file of a failed test does not block it
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);  // the (now empty) mount point
  }
  SmallFs(const SmallFs&) = delete;
  SmallFs& operator=(const SmallFs&) = delete;

  bool mounted() const { return mounted_; }
  const std::string& why() const { return why_; }
  const std::filesystem::path& dir() const { return dir_; }

  // remount,ro / remount,rw: writes fail with EROFS, even for root.
  bool set_read_only(bool ro) {
    const unsigned long flags = MS_REMOUNT | MS_NOSUID | MS_NODEV | (ro ? MS_RDONLY : 0);
    return ::mount("tmpfs", dir_.c_str(), "tmpfs", flags, options().c_str()) == 0;
  }
  // Grows (or shrinks) the filesystem in place; the files stay.
  bool resize(int64_t kib) {
    kib_ = kib;
    return ::mount("tmpfs", dir_.c_str(), "tmpfs", MS_REMOUNT | MS_NOSUID | MS_NODEV, options().c_str()) == 0;
  }

  int64_t free_bytes() const {
    struct statvfs s {};
    if (::statvfs(dir_.c_str(), &s) != 0) return -1;
    return static_cast<int64_t>(s.f_bavail) * static_cast<int64_t>(s.f_frsize);
  }
  // Writes <dir>/filler so that about `free_kib` KiB stay free (tmpfs counts
  // whole pages); returns false when the disk already has less free.
  bool fill_leaving(int64_t free_kib) {
    const int64_t want = free_bytes() - free_kib * 1024;
    if (want < 0) return false;
    const int fd = ::open((dir_ / "filler").c_str(), O_CREAT | O_WRONLY | O_APPEND, 0644);
    if (fd < 0) return false;
    const std::vector<char> block(64 * 1024, 'f');
    for (int64_t left = want - want % 4096; left > 0;) {
      const ssize_t w = ::write(fd, block.data(), static_cast<size_t>(std::min<int64_t>(left, 64 * 1024)));
      if (w <= 0) break;
      left -= w;
    }
    ::close(fd);
    return true;
  }
  void remove_filler() {
    std::error_code ec;
    std::filesystem::remove(dir_ / "filler", ec);
  }

 private:
  std::string options() const { return "size=" + std::to_string(kib_) + "k,mode=0755"; }

  std::filesystem::path dir_;
  int64_t kib_ = 0;
  bool mounted_ = false;
  std::string why_;
};

#define AUXFT_REQUIRE_SMALL_FS(fs) \
  if (!(fs).mounted()) GTEST_SKIP() << (fs).why()

inline std::string read_bytes(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

// The files under `dir` (recursive) whose name is a temp file "<name>.tmp.<pid>[.<n>]".
inline std::vector<std::string> temp_files_under(const std::filesystem::path& dir) {
  std::vector<std::string> out;
  std::error_code ec;
  for (std::filesystem::recursive_directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
    if (it->path().filename().string().find(".tmp.") != std::string::npos) out.push_back(it->path().string());
  return out;
}

}  // namespace auxft::testing
