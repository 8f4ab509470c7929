// JSON answers of `auxft serve` (docs/serve.md): every response body is JSON
// with Content-Type application/json, and every error is
//   {"error": "one line naming the problem"}
// with the status the API contract gives it (400 bad input, 401 token, 404,
// 405, 409 name conflict, 413 too large, 500 internal). Handlers throw
// ApiError; the server's exception handler turns it into that answer.
#pragma once

#include <httplib.h>

#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

namespace auxft::serve {

struct ApiError : std::runtime_error {
  ApiError(int status, const std::string& message) : std::runtime_error(message), status(status) {}
  int status;
};

inline void send_json(httplib::Response& res, int status, const nlohmann::json& body) {
  res.status = status;
  // error_handler_t::replace: bytes from a request (a name, a file name) that
  // are not UTF-8 never make dump() throw.
  res.set_content(body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), "application/json");
}

inline void send_error(httplib::Response& res, int status, const std::string& message) {
  send_json(res, status, nlohmann::json{{"error", message}});
}

}  // namespace auxft::serve
