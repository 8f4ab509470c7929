// Instance-name validation (see names.h).
#include "serve/names.h"

#include <cstdint>
#include <cstdio>

#include "serve/json_errors.h"

namespace auxft::serve {
namespace {

// The code point of the UTF-8 sequence at s[i] (advancing i), or -1 when the
// bytes are not well-formed UTF-8 (overlong forms and surrogates included).
int32_t next_code_point(std::string_view s, size_t& i) {
  const auto b = [&](size_t k) { return static_cast<uint8_t>(s[k]); };
  const uint8_t c = b(i);
  int len = c < 0x80 ? 1 : (c >> 5) == 0x6 ? 2 : (c >> 4) == 0xE ? 3 : (c >> 3) == 0x1E ? 4 : 0;
  if (len == 0 || i + len > s.size()) return -1;
  int32_t cp = len == 1 ? c : c & (0x7F >> len);
  for (int k = 1; k < len; ++k) {
    if ((b(i + k) & 0xC0) != 0x80) return -1;
    cp = (cp << 6) | (b(i + k) & 0x3F);
  }
  static constexpr int32_t kMin[] = {0, 0, 0x80, 0x800, 0x10000};
  if (cp < kMin[len] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return -1;
  i += len;
  return cp;
}

// The name for an error message: printable ASCII as is, other bytes as \xNN, cut at 80.
std::string escaped(std::string_view s) {
  std::string out;
  for (size_t i = 0; i < s.size() && out.size() < 80; ++i) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c >= 0x20 && c < 0x7F && c != '"' && c != '\\') {
      out += static_cast<char>(c);
    } else {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02X", c);
      out += hex;
    }
  }
  return s.size() > 80 ? out + "..." : out;
}

}  // namespace

std::string name_problem(std::string_view name) {
  if (name.empty()) return "a name must not be empty";
  if (name.size() > kMaxNameBytes)
    return "a name must be at most " + std::to_string(kMaxNameBytes) + " bytes (got " + std::to_string(name.size()) + ")";
  if (name.front() == ' ' || name.back() == ' ') return "a name must not start or end with a space";
  for (size_t i = 0; i < name.size();) {
    const int32_t cp = next_code_point(name, i);
    if (cp < 0) return "a name must be valid UTF-8";
    if (cp < 0x20 || (cp >= 0x7F && cp <= 0x9F)) return "a name must not contain control characters";
    if (cp == '/' || cp == '\\') return "a name must not contain '/' or '\\'";
  }
  return "";
}

void check_name(std::string_view name, std::string_view field) {
  const std::string why = name_problem(name);
  if (!why.empty()) throw ApiError(400, std::string(field) + ": " + why + " (got \"" + escaped(name) + "\")");
}

}  // namespace auxft::serve
