#pragma once
// The `auxft serve` page (serve/page/index.html, app.js, app.css), embedded in
// the binary at build time by serve/page/embed_page.cmake. No request path
// ever reaches the filesystem: the server answers only these names.
#include <string_view>

namespace auxft::serve {

// The bytes of "index.html", "app.js" or "app.css"; an empty view for any other name.
// Defined in the generated <build>/serve/page_embedded.cpp.
std::string_view page_file(std::string_view name);

// The Content-Type to send with page_file(name); empty for an unknown name.
inline std::string_view page_content_type(std::string_view name) {
  if (name == "index.html") return "text/html; charset=utf-8";
  if (name == "app.js") return "text/javascript; charset=utf-8";
  if (name == "app.css") return "text/css; charset=utf-8";
  return {};
}

}  // namespace auxft::serve
