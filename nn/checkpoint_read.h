// Reading checkpoint metadata with errors that name the file, the key and the
// value (private to nn/checkpoint*.cpp).
#pragma once

#include <charconv>
#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>

namespace auxft::nn::ckpt_read {

[[noreturn]] inline void bad_key(const std::string& path, const std::string& key, const std::string& value,
                                 const std::string& why) {
  throw std::runtime_error(path + ": metadata " + key + " '" + value + "' " + why);
}

// The whole string as a decimal integer in [lo, hi] (no sign tricks, no trailing text).
inline bool parse_bounded(const std::string& s, int64_t lo, int64_t hi, int64_t& v) {
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
  return ec == std::errc() && end == s.data() + s.size() && v >= lo && v <= hi;
}

struct MetaReader {
  const std::map<std::string, std::string>& m;
  const std::string& path;

  const std::string* find(const std::string& key) const {
    auto it = m.find(key);
    return it == m.end() ? nullptr : &it->second;
  }
  [[noreturn]] void missing(const std::string& key, const std::string& why) const {
    throw std::runtime_error(path + ": metadata has no " + key + " " + why);
  }
  const std::string& at(const std::string& key) const {
    const std::string* v = find(key);
    if (!v) missing("'" + key + "'", "(required)");
    return *v;
  }
  std::string str_or(const std::string& key, const std::string& fallback = "") const {
    const std::string* v = find(key);
    return v ? *v : fallback;
  }
  int64_t bounded_int(const std::string& key, int64_t lo, int64_t hi) const {
    const std::string& s = at(key);
    int64_t v = 0;
    if (!parse_bounded(s, lo, hi, v))
      bad_key(path, key, s, "is not an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    return v;
  }
  // parse(value), its error wrapped to name the file and the key.
  template <typename Parse>
  auto parsed(const std::string& key, Parse parse) const {
    const std::string& s = at(key);
    try {
      return parse(s);
    } catch (const std::exception& e) {
      bad_key(path, key, s, e.what());
    }
  }
};

}  // namespace auxft::nn::ckpt_read
