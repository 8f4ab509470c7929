#include "util/parse.h"

#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <limits>

namespace auxft::util {

namespace {

std::string quoted(std::string_view what, std::string_view text) {
  return std::string(what) + ": '" + std::string(text) + "'";
}

[[noreturn]] void not_a(std::string_view what, std::string_view text, const char* kind) {
  throw std::invalid_argument(quoted(what, text) + " is not " + kind);
}

}  // namespace

int64_t parse_int64(std::string_view text, std::string_view what) {
  int64_t v = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, v);  // no '+', no spaces, base 10
  if (ec == std::errc::result_out_of_range)
    throw std::out_of_range(quoted(what, text) + " is out of the 64-bit integer range");
  if (ec != std::errc() || ptr != end) not_a(what, text, "an integer");
  return v;
}

int64_t parse_int64_in(std::string_view text, int64_t lo, int64_t hi, std::string_view what) {
  const int64_t v = parse_int64(text, what);
  if (v < lo || v > hi)
    throw std::out_of_range(quoted(what, text) + " is out of range: must be between " + std::to_string(lo) +
                            " and " + std::to_string(hi));
  return v;
}

int parse_int(std::string_view text, std::string_view what) {
  return static_cast<int>(
      parse_int64_in(text, std::numeric_limits<int>::min(), std::numeric_limits<int>::max(), what));
}

uint64_t parse_uint64(std::string_view text, std::string_view what) {
  if (!text.empty() && text.front() == '-') not_a(what, text, "a non-negative integer");
  uint64_t v = 0;
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, v);
  if (ec == std::errc::result_out_of_range)
    throw std::out_of_range(quoted(what, text) + " is out of the 64-bit integer range");
  if (ec != std::errc() || ptr != end) not_a(what, text, "a non-negative integer");
  return v;
}

double parse_double(std::string_view text, std::string_view what) {
  // strtod needs a terminated string; it also accepts leading spaces, which we do not.
  const std::string s(text);
  if (s.empty() || std::isspace(static_cast<unsigned char>(s.front()))) not_a(what, text, "a number");
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size()) not_a(what, text, "a number");
  if (errno == ERANGE && std::isinf(v)) throw std::out_of_range(quoted(what, text) + " is too large");
  return v;
}

float parse_float(std::string_view text, std::string_view what) {
  const double v = parse_double(text, what);
  if (std::isfinite(v) && std::fabs(v) > static_cast<double>(std::numeric_limits<float>::max()))
    throw std::out_of_range(quoted(what, text) + " is too large for a float");
  return static_cast<float>(v);
}

}  // namespace auxft::util
