// The shared numeric option checks of the auxft CLI (apps/cli_limits.h).
#include "apps/cli_limits.h"

#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

#include "util/parse.h"

namespace auxft::apps {
namespace {

// A bound as the user would type it: 1 not 1.000000, 0.5 not 0.500000.
std::string bound_text(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

std::string out_of_range(const std::string& text, const std::string& lo, const std::string& hi) {
  return text + " is out of range: must be between " + lo + " and " + hi;
}

}  // namespace

std::string int_range_error(const std::string& text, int64_t lo, int64_t hi) {
  int64_t v = 0;
  try {
    v = util::parse_int64(text, "option");
  } catch (const std::out_of_range&) {  // beyond 64 bits: out of range all the same
    return out_of_range(text, std::to_string(lo), std::to_string(hi));
  } catch (const std::invalid_argument&) {
    return "'" + text + "' is not an integer";
  }
  if (v < lo || v > hi) return out_of_range(text, std::to_string(lo), std::to_string(hi));
  return {};
}

std::string real_range_error(const std::string& text, double lo, double hi) {
  double v = 0;
  try {
    v = util::parse_double(text, "option");
  } catch (const std::out_of_range&) {
    return out_of_range(text, bound_text(lo), bound_text(hi));
  } catch (const std::invalid_argument&) {
    return "'" + text + "' is not a number";
  }
  if (!std::isfinite(v)) return text + " is not a finite number";
  if (v < lo || v > hi) return out_of_range(text, bound_text(lo), bound_text(hi));
  return {};
}

int64_t round_up_to_stride(int64_t size, int64_t stride) { return (size + stride - 1) / stride * stride; }

CLI::Validator IntRange(int64_t lo, int64_t hi) {
  return CLI::Validator([lo, hi](std::string& text) { return int_range_error(text, lo, hi); },
                        std::to_string(lo) + ".." + std::to_string(hi));
}

CLI::Validator RealRange(double lo, double hi) {
  return CLI::Validator([lo, hi](std::string& text) { return real_range_error(text, lo, hi); },
                        bound_text(lo) + ".." + bound_text(hi));
}

CLI::Validator IntListRange(int64_t lo, int64_t hi) {
  return CLI::Validator(
      [lo, hi](std::string& text) -> std::string {
        std::stringstream items(text);
        std::string item;
        while (std::getline(items, item, ','))
          if (std::string err = int_range_error(item, lo, hi); !err.empty()) return "'" + text + "': " + err;
        return text.empty() || text.back() == ',' ? "'" + text + "' has an empty item" : std::string();
      },
      "LIST of " + std::to_string(lo) + ".." + std::to_string(hi));
}

CLI::Validator StrideImageSize() {
  constexpr int64_t kStride = 32;
  return CLI::Validator(
      [](std::string& text) -> std::string {
        if (std::string err = int_range_error(text, kMinImageSize, kMaxImageSize); !err.empty()) return err;
        const int64_t size = util::parse_int64(text, "--imgsz");
        const int64_t rounded = round_up_to_stride(size, kStride);
        if (rounded != size) {
          std::fprintf(stderr, "WARNING: --imgsz %s is not a multiple of %lld (the largest stride): using %lld\n",
                       text.c_str(), static_cast<long long>(kStride), static_cast<long long>(rounded));
          text = std::to_string(rounded);
        }
        return {};
      },
      std::to_string(kMinImageSize) + ".." + std::to_string(kMaxImageSize));
}

}  // namespace auxft::apps
