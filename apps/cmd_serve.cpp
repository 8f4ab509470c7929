// auxft serve: the detector and the personal store behind a local web page.
//
//   auxft serve --model M [--store S] [--host 127.0.0.1] [--port 8000]
//               [--token T] [--imgsz N] [--conf 0.25] [--iou 0.7]
//               [--max-upload-mb 16] [--max-pixels 40000000] [--threads N]
//               [--features auxft|last|concat] [--timeout 10]
//
// Serves the page (serve/page/, compiled in) and the JSON API of
// docs/serve.md on 127.0.0.1 by default; another --host is warned about
// loudly. Prints "auxft serve: listening on http://HOST:PORT (loopback only)"
// and "store: PATH (N instances)", then serves until SIGINT / SIGTERM (exit
// 0). Every limit is checked here, at parse time, with the rule in the message.
#include <cstdio>
#include <memory>
#include <string>

#include "apps/cli_limits.h"
#include "apps/command.h"
#include "core/kernels/parallel.h"
#include "serve/server.h"

namespace auxft::apps {
namespace {

struct ServeArgs {
  serve::ServeOptions opt;
  int64_t max_upload_mb = 16;
  int threads = 0;
};

void run_serve(ServeArgs& a) {
  if (a.threads > 0) set_num_threads(a.threads);
  a.opt.max_upload_bytes = a.max_upload_mb << 20;
  serve::run_server(a.opt);
}

void setup_serve(CLI::App& root) {
  auto a = std::make_shared<ServeArgs>();
  serve::ServeOptions& o = a->opt;
  CLI::App* cmd = root.add_subcommand(
      "serve", "web page + JSON API: detect, enroll personal instances, list/rename/delete them (docs/serve.md)");
  cmd->add_option("--model", o.engine.model, "model file (.safetensors checkpoint, auxft export or .onnx)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--store", o.engine.store, "prototype store (JSON; created on the first enrolment)")
      ->capture_default_str();
  cmd->add_option("--host", o.host,
                  "address to listen on; only loopback (127.0.0.1, ::1, localhost) keeps the server private")
      ->capture_default_str();
  cmd->add_option("--port", o.port, "TCP port; 0 picks a free one (printed at start)")
      ->capture_default_str()
      ->check(IntRange(0, 65535));
  cmd->add_option("--token", o.token, "secret required in the X-Auxft-Token header of enroll, delete and rename");
  cmd->add_option("--imgsz", o.engine.imgsz, "network input, rounded up to a multiple of 32 (default: the model's)")
      ->transform(StrideImageSize());
  cmd->add_option("--conf", o.conf, "detect's default confidence threshold (?conf= overrides it)")
      ->capture_default_str()
      ->check(RealRange(0, 1));
  cmd->add_option("--iou", o.iou, "detect's default NMS IoU threshold (?iou= overrides it)")
      ->capture_default_str()
      ->check(RealRange(0, 1));
  cmd->add_option("--max-upload-mb", a->max_upload_mb, "largest request body in MiB (else 413)")
      ->capture_default_str()
      ->check(IntRange(1, 1024));
  cmd->add_option("--max-pixels", o.max_pixels,
                  "largest image, width x height, read from its header before decoding (else 413)")
      ->capture_default_str()
      ->check(IntRange(1, 1'000'000'000));
  cmd->add_option("--features", o.engine.features,
                  "auxft | last | concat for a new store (default: the store's, else auxft when the model has a "
                  "Translator, else last)")
      ->check(CLI::IsMember({"auxft", "last", "concat"}));
  cmd->add_option("--timeout", o.timeout_s, "seconds a client may take to send a request or read the answer")
      ->capture_default_str()
      ->check(IntRange(1, 300));
  cmd->add_option("--threads", a->threads, "CPU threads for inference (default: all)")->check(ThreadCount);
  cmd->callback([a] { run_serve(*a); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(serve, setup_serve);

}  // namespace auxft::apps
