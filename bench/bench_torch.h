// What the benches that compare with PyTorch share: running the torch
// reference script as a subprocess under the same thread count (and
// tcmalloc, which torch builds normally link), reading its one JSON line,
// the passive OpenMP wait policy, and `--threads 1,2` lists.
//
// Protocol of every reference script (bench/ref/*.py, tests/nn/ref/yolov8_ref.py
// bench): torch.set_num_threads(n), warm-up, then the median of the timed
// runs; one JSON line on stdout with the figures and "peak_rss_mb".
#pragma once

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

namespace auxft::bench {

// libgomp reads OMP_WAIT_POLICY before main; its default spins idle threads,
// which on a shared machine makes 2-thread timings measure the neighbours
// (for torch too, which inherits the variable). Unless the user chose,
// re-execute ourselves with PASSIVE, as apps/main.cpp does. Returns only when
// the policy is already set (or the exec failed: then carry on).
inline void ensure_passive_wait_policy(char** argv) {
  if (std::getenv("OMP_WAIT_POLICY")) return;
  setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
  execv("/proc/self/exe", argv);
}

inline const char* wait_policy() {
  const char* p = std::getenv("OMP_WAIT_POLICY");
  return p ? p : "(default)";
}

inline std::string default_python() {
  return std::filesystem::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3";
}

// This executable's path, for re-running one case in a fresh process.
inline std::string self_exe() { return std::filesystem::read_symlink("/proc/self/exe").string(); }

// "OPENBLAS_NUM_THREADS=n OMP_NUM_THREADS=n", plus LD_PRELOAD of tcmalloc
// when with_tcmalloc and the library is installed.
inline std::string thread_env(int threads, bool with_tcmalloc) {
  std::string env = "OPENBLAS_NUM_THREADS=" + std::to_string(threads) + " OMP_NUM_THREADS=" + std::to_string(threads);
  const char* tcmalloc = "/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4";
  if (with_tcmalloc && std::filesystem::exists(tcmalloc)) env += std::string(" LD_PRELOAD=") + tcmalloc;
  return env;
}

// The environment of the torch side at n threads.
inline std::string torch_env(int threads) { return thread_env(threads, true); }

// Runs cmd through the shell and returns its stdout; on a non-zero exit
// prints the command and what it wrote to stderr and returns "".
inline std::string run_capture(const std::string& cmd) {
  std::string out;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) {
    std::fprintf(stderr, "cannot start: %s\n", cmd.c_str());
    return out;
  }
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  if (pclose(p) != 0) {
    std::fprintf(stderr, "failed: %s\n%s", cmd.c_str(), out.c_str());
    return "";
  }
  return out;
}

// `"key": value` out of a script's one-line JSON; -1 when absent.
inline double json_number(const std::string& s, const char* key) {
  const std::string k = std::string("\"") + key + "\":";
  const size_t p = s.find(k);
  return p == std::string::npos ? -1.0 : std::atof(s.c_str() + p + k.size());
}

// `"key": "value"` out of the same JSON; "" when absent.
inline std::string json_string(const std::string& s, const char* key) {
  const std::string k = std::string("\"") + key + "\": \"";
  const size_t p = s.find(k);
  if (p == std::string::npos) return "";
  const size_t e = s.find('"', p + k.size());
  return e == std::string::npos ? "" : s.substr(p + k.size(), e - p - k.size());
}

// "1,2" -> {1, 2}. Exits with status 2 naming the value unless every entry is
// a positive integer.
// argv[i + 1] as the value of option argv[i] (i advanced past it); exits 2
// naming the option when the command line ends first.
inline std::string option_value(int argc, char** argv, int& i, const char* prog) {
  if (i + 1 >= argc) {
    std::fprintf(stderr, "%s: %s needs a value\n", prog, argv[i]);
    std::exit(2);
  }
  return argv[++i];
}

inline std::vector<int> parse_thread_list(const std::string& s, const char* prog) {
  std::vector<int> out;
  size_t p = 0;
  while (p <= s.size()) {
    const size_t c = std::min(s.find(',', p), s.size());
    const std::string item = s.substr(p, c - p);
    char* end = nullptr;
    const long v = std::strtol(item.c_str(), &end, 10);
    if (item.empty() || *end != '\0' || v < 1 || v > 1024) {
      std::fprintf(stderr, "%s: --threads '%s': expected a comma list of thread counts such as 1,2\n", prog, s.c_str());
      std::exit(2);
    }
    out.push_back(static_cast<int>(v));
    p = c + 1;
  }
  return out;
}

inline double peak_rss_mb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss / 1024.0;
}

inline double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// "%.1f", or "-" for a missing figure (< 0).
inline std::string fmt_ms(double ms) {
  if (ms < 0) return "-";
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", ms);
  return b;
}

// ours / torch as "0.87x", or "-" when either is missing.
inline std::string fmt_ratio(double ours, double torch) {
  if (ours < 0 || torch <= 0) return "-";
  char b[32];
  std::snprintf(b, sizeof b, "%.2fx", ours / torch);
  return b;
}

}  // namespace auxft::bench
