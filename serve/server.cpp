// Start, limits, static routes, health/model and stop of `auxft serve` (see server.h).
#include "serve/server.h"

#include <signal.h>
#include <unistd.h>

#include <cerrno>

#include <chrono>
#include <filesystem>
#include <new>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <thread>

#include "personalize/store.h"
#include "serve/json_errors.h"
#include "serve/page.h"
#include "serve/request_fields.h"
#include "serve/routes.h"

namespace auxft::serve {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

std::string mib(int64_t bytes) { return std::to_string(bytes >> 20) + " MiB"; }

// The JSON body of the errors httplib answers itself (no route, a body over
// the limit, a malformed request); answers a handler wrote are left alone.
httplib::Server::HandlerResponse library_error(const ServeOptions& opt, const httplib::Request& req,
                                               httplib::Response& res) {
  if (!res.body.empty()) return httplib::Server::HandlerResponse::Unhandled;
  switch (res.status) {
    case 404: send_error(res, 404, "no such path: " + req.path); break;
    case 413:
      send_error(res, 413, "the request body is over the limit of " + mib(opt.max_upload_bytes) + " (--max-upload-mb)");
      break;
    case 414: send_error(res, 414, "the request URI is too long"); break;
    default: send_error(res, res.status, "bad HTTP request (status " + std::to_string(res.status) + ")"); break;
  }
  return httplib::Server::HandlerResponse::Handled;
}

// Other methods on the API's paths: 405 with the allowed ones.
void add_method_not_allowed(httplib::Server& svr) {
  struct Route {
    const char* pattern;
    const char* allow;
  };
  static const Route routes[] = {{"/", "GET"}, {"/app.js", "GET"}, {"/app.css", "GET"},
                                 {"/api/health", "GET"}, {"/api/model", "GET"}, {"/api/instances", "GET"},
                                 {"/api/detect", "POST"}, {"/api/enroll", "POST"},
                                 {R"(/api/instances/[^/]+)", "DELETE"}, {R"(/api/instances/[^/]+/rename)", "POST"}};
  for (const Route& r : routes) {
    const std::string allow = r.allow;
    auto refuse = [allow](const httplib::Request& req, httplib::Response& res) {
      res.set_header("Allow", allow);
      send_error(res, 405, req.method + " " + req.path + ": method not allowed (use " + allow + ")");
    };
    if (allow != "GET") svr.Get(r.pattern, refuse);
    if (allow != "POST") svr.Post(r.pattern, refuse);
    if (allow != "DELETE") svr.Delete(r.pattern, refuse);
    svr.Put(r.pattern, refuse);
    svr.Patch(r.pattern, refuse);
  }
}

void add_page_routes(httplib::Server& svr) {
  for (const char* name : {"index.html", "app.js", "app.css"}) {
    const std::string file = name, path = file == "index.html" ? "/" : "/" + file;
    svr.Get(path, guarded([file](const httplib::Request&, httplib::Response& res) {
      const std::string_view bytes = page_file(file);
      if (bytes.empty()) throw ApiError(404, "the page file " + file + " is not in this build");
      res.set_header("Cache-Control", "no-cache");
      res.set_header("X-Content-Type-Options", "nosniff");
      res.set_content(std::string(bytes), std::string(page_content_type(file)).c_str());
    }));
  }
}

void add_info_routes(httplib::Server& svr, ServerContext& ctx) {
  svr.Get("/api/health", guarded([&ctx](const httplib::Request&, httplib::Response& res) {
    const double up = std::chrono::duration<double>(Clock::now() - ctx.started).count();
    send_json(res, 200, {{"status", "ok"}, {"instances", ctx.engine.instance_count()}, {"uptime_s", up}});
  }));
  svr.Get("/api/model", guarded([&ctx](const httplib::Request&, httplib::Response& res) {
    const Engine& e = ctx.engine;
    send_json(res, 200,
              {{"model", std::filesystem::path(e.model().path()).filename().string()},
               {"nc", e.model().nc()},
               {"classes", e.model().names()},
               {"imgsz", e.imgsz()},
               {"strides", {8, 16, 32}},
               {"feature_dim", e.feature_dim()},
               {"features", e.features()},
               {"token_required", !ctx.opt.token.empty()},
               {"max_upload_bytes", ctx.opt.max_upload_bytes},
               {"max_pixels", ctx.opt.max_pixels}});
  }));
}

void configure(httplib::Server& svr, const ServeOptions& opt) {
  const size_t threads = static_cast<size_t>(opt.http_threads);
  svr.new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  svr.set_payload_max_length(static_cast<size_t>(opt.max_upload_bytes));
  svr.set_read_timeout(opt.timeout_s, 0);
  svr.set_write_timeout(opt.timeout_s, 0);
  // An idle keep-alive connection holds one of the few threads: let it go soon.
  svr.set_keep_alive_timeout(2);
  svr.set_error_handler(httplib::Server::HandlerWithResponse(
      [&opt](const httplib::Request& req, httplib::Response& res) { return library_error(opt, req, res); }));
  // Last resort (guarded() catches first): no exception ends a connection thread.
  svr.set_exception_handler([](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
    send_error(res, 500, "internal error");
  });
}

// SIGINT / SIGTERM: the handler only writes a byte to a pipe (async-signal
// safe, whichever thread takes the signal); a watcher thread reads it and
// stops the server outside signal context.
int stop_pipe[2] = {-1, -1};

extern "C" void on_stop_signal(int) {
  const char byte = 1;
  [[maybe_unused]] const ssize_t n = ::write(stop_pipe[1], &byte, 1);
}

void stop_on_signals(httplib::Server& svr) {
  if (::pipe(stop_pipe) != 0) throw std::runtime_error("auxft serve: cannot create the stop pipe");
  struct sigaction sa{};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  ::sigaction(SIGINT, &sa, nullptr);
  ::sigaction(SIGTERM, &sa, nullptr);
  std::thread([&svr] {
    char byte = 0;
    while (::read(stop_pipe[0], &byte, 1) < 0 && errno == EINTR) {
    }
    svr.stop();
  }).detach();
}

}  // namespace

bool is_loopback_host(const std::string& host) {
  return host == "localhost" || host == "::1" || host.rfind("127.", 0) == 0;
}

httplib::Server::Handler guarded(std::function<void(const httplib::Request&, httplib::Response&)> handler) {
  return [handler = std::move(handler)](const httplib::Request& req, httplib::Response& res) {
    try {
      handler(req, res);
    } catch (const ApiError& e) {
      send_error(res, e.status, e.what());
    } catch (const std::bad_alloc&) {
      send_error(res, 500, req.path + ": out of memory");
    } catch (const std::invalid_argument& e) {
      send_error(res, 400, e.what());
    } catch (const std::out_of_range& e) {
      send_error(res, 400, e.what());
    } catch (const nlohmann::json::exception& e) {
      send_error(res, 400, std::string("JSON: ") + e.what());
    } catch (const personalize::StoreError& e) {
      send_error(res, 400, e.what());
    } catch (const std::exception& e) {
      send_error(res, 500, req.path + ": " + e.what());
    } catch (...) {
      send_error(res, 500, req.path + ": internal error");
    }
  };
}

void require_token(const ServerContext& ctx, const httplib::Request& req) {
  const std::string& want = ctx.opt.token;
  if (want.empty()) return;
  if (!req.has_header("X-Auxft-Token")) throw ApiError(401, "this server needs the X-Auxft-Token header (--token)");
  const std::string got = req.get_header_value("X-Auxft-Token");
  unsigned diff = got.size() != want.size();  // compared in full: the time does not tell how much matched
  for (size_t i = 0; i < want.size(); ++i) diff |= static_cast<unsigned>(want[i] ^ (i < got.size() ? got[i] : 0));
  if (diff) throw ApiError(401, "X-Auxft-Token: wrong token");
}

cv::Mat uploaded_image(const ServerContext& ctx, const httplib::Request& req, double& decode_ms) {
  const auto t0 = Clock::now();
  cv::Mat img = image_from_request(req, ctx.opt.max_pixels);
  decode_ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  return img;
}

int run_server(const ServeOptions& opt, std::FILE* out) {
  Engine engine(opt.engine);
  ServerContext ctx{opt, engine};
  httplib::Server svr;
  configure(svr, opt);
  add_page_routes(svr);
  add_info_routes(svr, ctx);
  add_detect_routes(svr, ctx);
  add_enroll_routes(svr, ctx);
  add_instance_routes(svr, ctx);
  add_method_not_allowed(svr);

  const int port = opt.port == 0 ? svr.bind_to_any_port(opt.host) : (svr.bind_to_port(opt.host, opt.port) ? opt.port : -1);
  if (port < 0)
    throw std::runtime_error("cannot listen on " + opt.host + ":" + std::to_string(opt.port) +
                             " (address in use, or not an address of this machine)");
  const bool loopback = is_loopback_host(opt.host);
  if (!loopback)
    std::fprintf(stderr,
                 "WARNING: auxft serve: --host %s accepts connections from ALL interfaces it covers: anyone who can "
                 "reach this machine can use the detector%s\n",
                 opt.host.c_str(), opt.token.empty() ? " and change the store (no --token)" : "");
  const std::string shown = opt.host.find(':') != std::string::npos ? "[" + opt.host + "]" : opt.host;
  std::fprintf(out, "auxft serve: listening on http://%s:%d %s\n", shown.c_str(), port,
               loopback ? "(loopback only)" : "(ALL interfaces: anyone on the network can use it)");
  std::fprintf(out, "store: %s (%zu instances)\n", opt.engine.store.c_str(), engine.instance_count());
  std::fflush(out);

  stop_on_signals(svr);
  svr.listen_after_bind();
  std::fprintf(out, "auxft serve: stopped\n");
  std::fflush(out);
  return 0;
}

}  // namespace auxft::serve
