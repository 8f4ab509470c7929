// Fuzz target: ONNX, both ways (export/onnx_writer.h, export/onnx_reader.h).
//  1. The raw input as an .onnx file: looks_like_onnx and read_onnx_info
//     (our own protobuf reader) must reject or read it, never crash.
//  2. Round trip: a small YOLOv8n graph (2 classes, built once) written by
//     write_onnx at an input size and with metadata taken from the input
//     (byte 0: H, byte 1: W, each 32..256; then "key=value" lines), read
//     back by read_onnx_info: the metadata and the output shape must be what
//     was written. (onnx.checker is not available here: Debian 12 has no
//     python3-onnx; OpenCV DNN loading is covered by tests/export.)
#include <sstream>

#include "export/fold_bn.h"
#include "export/frozen_model.h"
#include "export/onnx_reader.h"
#include "export/onnx_writer.h"
#include "fuzz/fuzz_support.h"
#include "nn/yolo/yolov8.h"

namespace ex = auxft::exporting;

namespace {

constexpr int64_t kClasses = 2;

const ex::FrozenGraph& small_graph() {
  static const ex::FrozenGraph g = [] {
    auxft::nn::YoloV8Options yo;
    yo.scale = 'n';
    yo.nc = kClasses;
    auxft::nn::YoloV8 yolo(yo);
    yolo.eval();
    auxft::nn::NamedTensors keep;
    for (auto& kv : yolo.state_dict())
      if (kv.first.find("num_batches_tracked") == std::string::npos && kv.first.find(".dfl.") == std::string::npos)
        keep.push_back(kv);
    return ex::build_frozen_graph(ex::fold_batchnorm(keep), kClasses, auxft::nn::ResampleRule::reference);
  }();
  return g;
}

std::map<std::string, std::string> metadata_from(std::string_view text) {
  std::map<std::string, std::string> m;
  std::istringstream lines{std::string(text)};
  for (std::string line; std::getline(lines, line);) {
    const size_t eq = line.find('=');
    if (eq != std::string::npos) m[line.substr(0, eq)] = line.substr(eq + 1);
  }
  return m;
}

void round_trip(const uint8_t* data, size_t size) {
  const int64_t H = 32 * (1 + (size > 0 ? data[0] % 8 : 0));
  const int64_t W = 32 * (1 + (size > 1 ? data[1] % 8 : 0));
  const auto meta = metadata_from(auxft::fuzz::as_view(data + std::min<size_t>(size, 2), size - std::min<size_t>(size, 2)));
  const std::string path = auxft::fuzz::scratch_dir() + "/roundtrip.onnx";
  ex::write_onnx(path, small_graph(), H, W, meta);
  const ex::OnnxFileInfo info = ex::read_onnx_info(path);
  if (info.metadata != meta) throw std::logic_error("onnx: metadata_props do not read back as written");
  const ex::OnnxValue* out = info.output("output0");
  const int64_t anchors = (H / 8) * (W / 8) + (H / 16) * (W / 16) + (H / 32) * (W / 32);
  if (!out || out->shape != auxft::Shape{1, 4 + kClasses, anchors})
    throw std::logic_error("onnx: output0 does not read back as [1, 4 + nc, A]");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace auxft;
  const std::string_view bytes = fuzz::as_view(data, size);
  (void)ex::looks_like_onnx(std::string(bytes));
  const std::string path = fuzz::write_scratch("input.onnx", bytes);
  fuzz::accepts([&] { (void)ex::read_onnx_info(path); });
  round_trip(data, size);  // the writer must accept any metadata: no accepts() here
  return 0;
}
