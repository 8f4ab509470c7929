// What a model file is, told by its content (not its extension): the first
// step of every loader, so a wrong file gets one line saying what it is and
// what was expected instead of a parse error from the wrong reader.
//   safetensors  8-byte little-endian header length, then a JSON object
//   onnx         a protobuf ModelProto with a graph (export/onnx_reader.h)
//   torch_zip    a zip ("PK\3\4"): ultralytics .pt / torch .pth (`auxft convert`)
#pragma once

#include <string>

namespace auxft::exporting {

enum class ModelFileType { safetensors, onnx, torch_zip, unknown };

ModelFileType sniff_model_file(const std::string& path);

// A short phrase for messages: "an ONNX model", "plain YOLOv8 weights", "a
// training checkpoint", "an exported model (auxft-frozen-1)", "a training
// state (resume reads it)", "a PyTorch zip (.pt/.pth)", "a safetensors file
// of format 'x'", "not a model file". Reads the safetensors header only.
std::string describe_model_file(const std::string& path);

// The safetensors "__metadata__" "format" value, "" when absent or unreadable.
std::string safetensors_format(const std::string& path);

}  // namespace auxft::exporting
