// Names that come from files (class names, instance names, file names) may
// hold control bytes: an ESC sequence in a class name would rewrite the
// user's terminal, a '/' or a leading '.' in a name used as a file name would
// write outside the intended folder or hide the file. These two functions are
// the one place such names are made safe for a log line or a file name.
#pragma once

#include <string>
#include <string_view>

namespace auxft::util {

// `s` with every control byte (0x00-0x1f, 0x7f) and the backslash written as
// \xNN (so the escaped form is unambiguous); other bytes, UTF-8 included, are
// kept. For log lines and error messages.
std::string printable(std::string_view s);

// `s` usable as one path component: control bytes, '/' and '\' become '_'; a
// name starting with '.' gets a '_' in front (no hidden files, no "." or
// ".."); an empty name becomes "_". Different names may map to the same component; callers that
// need distinct files keep their own index in the name.
std::string safe_file_component(std::string_view s);

}  // namespace auxft::util
