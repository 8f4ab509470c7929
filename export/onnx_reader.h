// Reading what a caller needs to know about an ONNX file without running it:
// the graph's inputs and outputs (name, static shape), its metadata_props
// (our writer stores the checkpoint's: arch, nc, names, imgsz, strides, ...)
// and the parameter count of its initializers. A small protobuf reader of our
// own (field numbers as in onnx_writer.cpp; no ONNX or protobuf library).
// The graph itself is run by OpenCV DNN (export/detector_onnx.h).
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "core/tensor.h"

namespace auxft::exporting {

struct OnnxValue {
  std::string name;
  Shape shape;  // -1 for a symbolic or unknown dimension
};

struct OnnxInitializer {
  std::string name;
  int64_t numel = 0;
};

struct OnnxFileInfo {
  int64_t ir_version = 0;
  std::string producer;
  std::map<std::string, std::string> metadata;  // metadata_props
  std::vector<OnnxValue> inputs;                // graph inputs that are not initializers
  std::vector<OnnxValue> outputs;
  std::vector<OnnxInitializer> initializers;

  const OnnxValue* output(const std::string& name) const;
};

// True when the bytes parse as an ONNX ModelProto at the top level (every
// field well formed, a graph present). Cheap: length-delimited fields are
// skipped, not parsed.
bool looks_like_onnx(const std::string& bytes);
// True when the file at path does (reads it).
bool is_onnx_file(const std::string& path);

// Throws std::runtime_error "<path>: ..." when the file is not a readable ONNX model.
OnnxFileInfo read_onnx_info(const std::string& path);

}  // namespace auxft::exporting
