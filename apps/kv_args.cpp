#include "apps/kv_args.h"

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <optional>

namespace auxft::apps {
namespace {

// "epochs=3" -> key "epochs", value "3"; false unless key is a name.
bool split_key_value(const std::string& token, std::string& key, std::string& value) {
  const size_t eq = token.find('=');
  if (eq == std::string::npos || eq == 0 || !std::isalpha(static_cast<unsigned char>(token[0]))) return false;
  key = token.substr(0, eq);
  const bool name = std::all_of(key.begin(), key.end(), [](unsigned char c) { return std::isalnum(c) || c == '_' || c == '-'; });
  if (!name) return false;
  std::replace(key.begin(), key.end(), '_', '-');
  value = token.substr(eq + 1);
  return true;
}

const CLI::App* subcommand_named(const CLI::App& app, const std::string& name) {
  for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; }))
    if (sub->check_name(name)) return sub;
  return nullptr;
}

// CLI11's flag words (detail::to_flag_value); nullopt for anything else.
std::optional<bool> flag_word(std::string v) {
  std::transform(v.begin(), v.end(), v.begin(), [](unsigned char c) { return std::tolower(c); });
  if (v == "true" || v == "1" || v == "yes" || v == "on" || v == "t" || v == "y") return true;
  if (v == "false" || v == "0" || v == "no" || v == "off" || v == "f" || v == "n") return false;
  return std::nullopt;
}

// The --form of key=value in cmd; empty when nothing is to be passed.
std::vector<std::string> rewritten(const CLI::App& cmd, const std::string& key, const std::string& value) {
  if (cmd.get_option_no_throw("--" + key)) return {"--" + key + "=" + value};
  const std::optional<bool> on = flag_word(value);
  if (on && cmd.get_option_no_throw("--no-" + key)) return *on ? std::vector<std::string>{} : std::vector<std::string>{"--no-" + key};
  return {"--" + key + "=" + value};  // unknown: CLI11 names it
}

// Whether `token` is an option of cmd that takes the next token as its value.
bool takes_next_value(const CLI::App& cmd, const std::string& token) {
  if (token.size() < 2 || token[0] != '-' || token.find('=') != std::string::npos) return false;
  const CLI::Option* opt = cmd.get_option_no_throw(token);
  return opt && opt->get_expected_min() > 0;
}

}  // namespace

std::vector<std::string> rewrite_key_value_args(const CLI::App& app, const std::vector<std::string>& args) {
  std::vector<std::string> out;
  const CLI::App* cmd = &app;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& token = args[i];
    std::string key, value;
    if (token == "--") {  // the rest goes through as it is
      out.insert(out.end(), args.begin() + static_cast<std::ptrdiff_t>(i), args.end());
      break;
    }
    if (token.empty() || token[0] == '-') {
      out.push_back(token);
      if (takes_next_value(*cmd, token) && i + 1 < args.size()) out.push_back(args[++i]);
    } else if (const CLI::App* sub = subcommand_named(*cmd, token)) {
      cmd = sub;
      out.push_back(token);
    } else if (split_key_value(token, key, value) && !std::filesystem::exists(token)) {
      for (std::string& t : rewritten(*cmd, key, value)) out.push_back(std::move(t));
    } else {
      out.push_back(token);
    }
  }
  return out;
}

}  // namespace auxft::apps
