// The pieces of `auxft serve`'s router (serve/server.cpp): what every
// handler shares, and one function per group of routes (api_*.cpp).
#pragma once

#include <httplib.h>

#include <chrono>
#include <functional>
#include <string>

#include "serve/engine.h"
#include "serve/image_cache.h"
#include "serve/server.h"

namespace auxft::serve {

struct ServerContext {
  const ServeOptions& opt;
  Engine& engine;
  ImageCache images{16};
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();
};

// Wraps a handler so that whatever it throws becomes a JSON error answer
// (ApiError: its status; bad input: 400; anything else: 500).
httplib::Server::Handler guarded(std::function<void(const httplib::Request&, httplib::Response&)> handler);

// ApiError 401 unless the request carries the --token (when one is set).
void require_token(const ServerContext& ctx, const httplib::Request& req);

// The uploaded image: the multipart field `image`, else the raw body. Decoded
// with the server's pixel limit (serve/upload_image.h); ApiError otherwise.
cv::Mat uploaded_image(const ServerContext& ctx, const httplib::Request& req, double& decode_ms);

void add_detect_routes(httplib::Server& svr, ServerContext& ctx);     // POST /api/detect
void add_enroll_routes(httplib::Server& svr, ServerContext& ctx);     // POST /api/enroll
void add_instance_routes(httplib::Server& svr, ServerContext& ctx);   // /api/instances...

}  // namespace auxft::serve
