// One bound on the thread counts a user can ask for (--threads, --workers,
// DataLoader workers, synth threads, set_num_threads). Without it a typo such
// as --threads 100000 crashes libgomp (it cannot allocate that many stacks)
// or aborts std::thread, and --threads 5000 turns one image into minutes of
// thread start-up.
//
// The bound is a fixed number rather than a multiple of
// std::thread::hardware_concurrency(): the same command line then means the
// same thing (and the same error) on every machine and in CI, and 256 is above
// the core count of the machines a CPU engine runs on while still starting in
// well under a second on a 2-core one.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

namespace auxft::util {

inline constexpr int kMaxThreads = 256;

// "" when 0 <= requested <= kMaxThreads (0 means "the default": all cores for
// --threads, none for --workers), else the reason:
// "100000 is out of range: must be between 0 and 256".
std::string thread_count_error(int64_t requested);

// The same for a count still in text (a command-line value): also
// "'abc' is not an integer".
std::string thread_count_error(std::string_view text);

// requested as an int when in range; else throws std::invalid_argument
// "<what> 100000 is out of range: must be between 0 and 256", e.g. what =
// "--threads" or "DataLoader: workers".
int checked_thread_count(int64_t requested, std::string_view what);

// For library calls that take any count: requested clamped to [1, kMaxThreads].
int clamp_thread_count(int64_t requested);

}  // namespace auxft::util
