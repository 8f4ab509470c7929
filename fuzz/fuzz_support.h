// Shared by the fuzz targets (fuzz/fuzz_*.cpp): a scratch file for parsers
// that take a path, and the rule of what a parser may do with bad bytes.
//
// A parser may reject an input by throwing std::runtime_error (DataError,
// StoreError, CacheError, ... all derive from it). Anything else escaping
// (std::bad_alloc from a tiny input, std::logic_error such as out_of_range,
// a foreign library's exception) reaches libFuzzer as an uncaught exception,
// i.e. a crash: a finding. So do sanitizer reports, leaks and timeouts.
#pragma once
#include <sys/stat.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <system_error>

namespace auxft::fuzz {

inline std::string_view as_view(const uint8_t* data, size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

// A per-process scratch folder under TMPDIR (or /tmp), made on first use and
// removed with everything in it when the process exits normally (the replay
// ctest, a libFuzzer run reaching -max_total_time); after a crash it stays
// for the post-mortem.
class ScratchDir {
 public:
  ScratchDir() {
    const char* tmp = std::getenv("TMPDIR");
    path_ = std::string(tmp && *tmp ? tmp : "/tmp") + "/auxft_fuzz_" + std::to_string(::getpid());
    ::mkdir(path_.c_str(), 0700);
  }
  ~ScratchDir() {
    std::error_code ec;  // best effort: nothing to report to at exit
    std::filesystem::remove_all(path_, ec);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

inline const std::string& scratch_dir() {
  static const ScratchDir dir;
  return dir.path();
}

// Writes bytes to <scratch>/<name> (overwriting) and returns the path.
inline std::string write_scratch(const std::string& name, std::string_view bytes) {
  const std::string path = scratch_dir() + "/" + name;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!out) throw std::logic_error("fuzz: cannot write scratch file " + path);  // not the parser's fault: abort
  return path;
}

// Runs f; an expected rejection (std::runtime_error) is swallowed, so the
// fuzzer goes on. Returns true when f completed without one.
template <class F>
bool accepts(F&& f) {
  try {
    f();
    return true;
  } catch (const std::runtime_error& e) {
    if (std::getenv("AUXFT_FUZZ_VERBOSE")) std::fprintf(stderr, "rejected: %s\n", e.what());
    return false;
  }
}

}  // namespace auxft::fuzz
