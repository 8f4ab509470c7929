// The --help formatter of every auxft command. CLI11 shows a flag that has a
// default flag value (e.g. the negated "!--no-augment") as "--no-augment{false}";
// a user reads that as part of the name. The name is shown alone, as every
// other flag, and the help text says what the flag does.
#pragma once

#include <CLI/CLI.hpp>

#include <string>

namespace auxft::apps {

class HelpFormatter : public CLI::Formatter {
 public:
  std::string make_option_name(const CLI::Option* opt, bool is_positional) const override {
    return without_flag_values(CLI::Formatter::make_option_name(opt, is_positional));
  }

  // "--x{false}, -y{3}" -> "--x, -y": every "{...}" segment dropped.
  static std::string without_flag_values(const std::string& names) {
    std::string out;
    int depth = 0;
    for (char c : names) {
      if (c == '{') ++depth;
      else if (c == '}' && depth > 0) --depth;
      else if (depth == 0) out += c;
    }
    return out;
  }
};

}  // namespace auxft::apps
