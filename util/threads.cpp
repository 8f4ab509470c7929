#include "util/threads.h"

#include <algorithm>
#include <stdexcept>

#include "util/parse.h"

namespace auxft::util {

std::string thread_count_error(int64_t requested) {
  if (requested >= 0 && requested <= kMaxThreads) return {};
  return std::to_string(requested) + " is out of range: must be between 0 and " + std::to_string(kMaxThreads);
}

std::string thread_count_error(std::string_view text) {
  try {
    return thread_count_error(parse_int64(text, "thread count"));
  } catch (const std::out_of_range&) {  // beyond 64 bits: out of range all the same
    return std::string(text) + " is out of range: must be between 0 and " + std::to_string(kMaxThreads);
  } catch (const std::invalid_argument&) {
    return "'" + std::string(text) + "' is not an integer";
  }
}

int checked_thread_count(int64_t requested, std::string_view what) {
  const std::string err = thread_count_error(requested);
  if (!err.empty()) throw std::invalid_argument(std::string(what) + " " + err);
  return static_cast<int>(requested);
}

int clamp_thread_count(int64_t requested) {
  return static_cast<int>(std::clamp<int64_t>(requested, 1, kMaxThreads));
}

}  // namespace auxft::util
