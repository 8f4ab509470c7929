#include "util/write_error.h"

#include <cctype>
#include <cstring>

namespace auxft::util {

std::string write_error_message(const std::filesystem::path& path, int err) {
  std::string why = err != 0 ? std::strerror(err) : "unknown error";
  // strerror says "No space left on device"; mid-sentence it reads lower case.
  if (!why.empty()) why[0] = static_cast<char>(std::tolower(static_cast<unsigned char>(why[0])));
  return why + " writing " + path.string();
}

}  // namespace auxft::util
