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
#include <fstream>
#include <stdexcept>
#include <string>
#include <string_view>

namespace auxft::fuzz {

inline std::string_view as_view(const uint8_t* data, size_t size) {
  return {reinterpret_cast<const char*>(data), size};
}

// A per-process scratch folder under TMPDIR (or /tmp), made once.
inline const std::string& scratch_dir() {
  static const std::string dir = [] {
    const char* tmp = std::getenv("TMPDIR");
    std::string d = std::string(tmp && *tmp ? tmp : "/tmp") + "/auxft_fuzz_" + std::to_string(::getpid());
    ::mkdir(d.c_str(), 0700);
    return d;
  }();
  return dir;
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
