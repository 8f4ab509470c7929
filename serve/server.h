// `auxft serve`: the HTTP server (cpp-httplib) in front of an Engine
// (serve/engine.h), serving the embedded page (serve/page.h) and the JSON API
// of docs/serve.md. Bounded everywhere: a fixed pool of connection threads,
// a body limit (413), a pixel limit read from the image header before
// decoding (413), request read/write timeouts, one inference at a time; any
// failure inside a request is answered as JSON (400 ... 500) and the server
// goes on. No request path ever reaches the filesystem: the page's three
// files are compiled in and the store path is fixed at start.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>

#include "serve/engine.h"

namespace auxft::serve {

struct ServeOptions {
  EngineOptions engine;                  // model, store, features, imgsz
  std::string host = "127.0.0.1";
  int port = 8000;                       // 0: a free port
  std::string token;                     // required in X-Auxft-Token for enroll / delete / rename when set
  float conf = 0.25f, iou = 0.7f;        // detect's defaults (the query may override them)
  int64_t max_upload_bytes = int64_t{16} << 20;
  int64_t max_pixels = 40'000'000;
  int timeout_s = 10;                    // read and write timeout of one request
  int http_threads = 8;                  // connections served at once
};

// true for 127.0.0.0/8, ::1 and "localhost".
bool is_loopback_host(const std::string& host);

// Starts the server, prints "auxft serve: listening on http://HOST:PORT
// (loopback only)" and "store: PATH (N instances)" to `out` (flushed), and
// serves until SIGINT or SIGTERM. Returns 0 after a clean stop; throws
// (naming the model, store or address) when it cannot start.
int run_server(const ServeOptions& opt, std::FILE* out = stdout);

}  // namespace auxft::serve
