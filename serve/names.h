// The rule for an instance name sent to `auxft serve` (enroll, rename): 1 to
// 64 bytes of valid UTF-8, no control characters (U+0000-U+001F, U+007F-U+009F),
// no '/' or '\\', no leading or trailing space. The name is only ever a key in
// the store's JSON, never a path; the rule keeps it printable and one line.
#pragma once

#include <string>
#include <string_view>

namespace auxft::serve {

inline constexpr size_t kMaxNameBytes = 64;

// "" when `name` follows the rule, else the rule it breaks.
std::string name_problem(std::string_view name);

// Throws ApiError 400 "<field>: <rule> (got "<name, escaped>")" when the name breaks the rule.
void check_name(std::string_view name, std::string_view field);

}  // namespace auxft::serve
