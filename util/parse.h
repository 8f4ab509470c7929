// Parsing numbers and looking up keys with errors a user can act on. The
// standard calls say only "stoll", "stoi" or "map::at" when they fail; these
// say what was being read and the text that was there:
//   parse_int64("12x", "weights.safetensors: metadata 'imgsz'")
//     -> std::invalid_argument("weights.safetensors: metadata 'imgsz': '12x' is not an integer")
// The whole text must be the number (no trailing characters, no spaces).
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>

namespace auxft::util {

// Decimal integer (an optional leading '-'); throws std::invalid_argument when
// the text is not one, std::out_of_range when it does not fit.
int64_t parse_int64(std::string_view text, std::string_view what);

// parse_int64, and the value must lie in [lo, hi] (std::out_of_range if not).
int64_t parse_int64_in(std::string_view text, int64_t lo, int64_t hi, std::string_view what);

// parse_int64_in over the range of int.
int parse_int(std::string_view text, std::string_view what);

// Non-negative decimal integer for sizes and indices.
uint64_t parse_uint64(std::string_view text, std::string_view what);

// Floating-point number as strtod reads it ("1.5", "-2e-3", "inf"); throws
// std::invalid_argument when the text is not one, std::out_of_range when it
// overflows.
double parse_double(std::string_view text, std::string_view what);

// parse_double narrowed to float (std::out_of_range when it overflows float).
float parse_float(std::string_view text, std::string_view what);

// map.at(key) that throws std::out_of_range("<what>: no '<key>'") instead of
// "map::at". Works for any map-like container keyed by std::string.
template <typename Map>
const typename Map::mapped_type& lookup(const Map& map, const std::string& key, std::string_view what) {
  const auto it = map.find(key);
  if (it == map.end()) throw std::out_of_range(std::string(what) + ": no '" + key + "'");
  return it->second;
}

}  // namespace auxft::util
