// ONNX metadata reader (see onnx_reader.h). Field numbers of onnx.proto:
// ModelProto{ir_version 1, producer_name 2, graph 7, metadata_props 14},
// StringStringEntryProto{key 1, value 2}, GraphProto{initializer 5, input 11,
// output 12}, TensorProto{dims 1, name 8}, ValueInfoProto{name 1, type 2},
// TypeProto{tensor_type 1}, TypeProto.Tensor{shape 2}, TensorShapeProto{dim 1},
// Dimension{dim_value 1, dim_param 2}.
#include "export/onnx_reader.h"

#include <fstream>
#include <iterator>
#include <set>
#include <stdexcept>
#include <string_view>

namespace auxft::exporting {
namespace {

// One field of a protobuf message: its number and either a varint or the bytes.
struct Field {
  int number = 0;
  int wire = 0;
  uint64_t varint = 0;
  std::string_view bytes;  // wire type 2
};

// Walks the fields of one message; ok() turns false on malformed input.
class PbReader {
 public:
  explicit PbReader(std::string_view b) : b_(b) {}
  bool next(Field& f) {
    if (pos_ >= b_.size() || bad_) return false;
    uint64_t key = 0;
    if (!read_varint(key)) return fail();
    f.number = static_cast<int>(key >> 3);
    f.wire = static_cast<int>(key & 7);
    if (f.number == 0) return fail();
    switch (f.wire) {
      case 0: return read_varint(f.varint) || fail();
      case 1: return skip(8);
      case 5: return skip(4);
      case 2: {
        uint64_t n = 0;
        if (!read_varint(n) || n > b_.size() - pos_) return fail();
        f.bytes = b_.substr(pos_, static_cast<size_t>(n));
        pos_ += static_cast<size_t>(n);
        return true;
      }
      default: return fail();  // groups (3, 4) and invalid types: ONNX uses none
    }
  }
  bool ok() const { return !bad_; }

 private:
  bool read_varint(uint64_t& v) {
    v = 0;
    for (int shift = 0; shift < 64; shift += 7) {
      if (pos_ >= b_.size()) return false;
      const auto c = static_cast<unsigned char>(b_[pos_++]);
      v |= static_cast<uint64_t>(c & 0x7f) << shift;
      if (!(c & 0x80)) return true;
    }
    return false;
  }
  bool skip(size_t n) {
    if (n > b_.size() - pos_) return fail();
    pos_ += n;
    return true;
  }
  bool fail() {
    bad_ = true;
    return false;
  }
  std::string_view b_;
  size_t pos_ = 0;
  bool bad_ = false;
};

Shape read_shape(std::string_view type_proto) {
  Shape shape;
  Field f;
  for (PbReader type(type_proto); type.next(f);) {
    if (f.number != 1 || f.wire != 2) continue;  // tensor_type
    Field t;
    for (PbReader tensor(f.bytes); tensor.next(t);) {
      if (t.number != 2 || t.wire != 2) continue;  // shape
      Field d;
      for (PbReader dims(t.bytes); dims.next(d);) {
        if (d.number != 1 || d.wire != 2) continue;
        int64_t value = -1;
        Field v;
        for (PbReader dim(d.bytes); dim.next(v);)
          if (v.number == 1 && v.wire == 0) value = static_cast<int64_t>(v.varint);
        shape.push_back(value);
      }
    }
  }
  return shape;
}

OnnxValue read_value_info(std::string_view b) {
  OnnxValue v;
  Field f;
  for (PbReader r(b); r.next(f);) {
    if (f.number == 1 && f.wire == 2) v.name = std::string(f.bytes);
    if (f.number == 2 && f.wire == 2) v.shape = read_shape(f.bytes);
  }
  return v;
}

OnnxInitializer read_initializer(std::string_view b) {
  OnnxInitializer init;
  init.numel = 1;
  Field f;
  for (PbReader r(b); r.next(f);) {
    if (f.number == 1 && f.wire == 0) init.numel *= static_cast<int64_t>(f.varint);
    if (f.number == 8 && f.wire == 2) init.name = std::string(f.bytes);
  }
  return init;
}

void read_graph(std::string_view b, OnnxFileInfo& info) {
  std::vector<OnnxValue> inputs;
  std::set<std::string> init_names;
  Field f;
  for (PbReader r(b); r.next(f);) {
    if (f.wire != 2) continue;
    if (f.number == 5) {
      info.initializers.push_back(read_initializer(f.bytes));
      init_names.insert(info.initializers.back().name);
    }
    if (f.number == 11) inputs.push_back(read_value_info(f.bytes));
    if (f.number == 12) info.outputs.push_back(read_value_info(f.bytes));
  }
  // Older exporters also list initializers among the inputs.
  for (OnnxValue& v : inputs)
    if (!init_names.count(v.name)) info.inputs.push_back(std::move(v));
}

std::pair<std::string, std::string> read_entry(std::string_view b) {
  std::pair<std::string, std::string> kv;
  Field f;
  for (PbReader r(b); r.next(f);) {
    if (f.number == 1 && f.wire == 2) kv.first = std::string(f.bytes);
    if (f.number == 2 && f.wire == 2) kv.second = std::string(f.bytes);
  }
  return kv;
}

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot be opened");
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

const OnnxValue* OnnxFileInfo::output(const std::string& name) const {
  for (const OnnxValue& v : outputs)
    if (v.name == name) return &v;
  return nullptr;
}

bool looks_like_onnx(const std::string& bytes) {
  // ModelProto's fields run 1..20; a safetensors file (8-byte length, then
  // JSON) or a zip ("PK") fails on its first bytes.
  PbReader r(bytes);
  Field f;
  bool graph = false;
  while (r.next(f)) {
    if (f.number > 20) return false;
    if (f.number == 7 && f.wire == 2) graph = true;
  }
  return r.ok() && graph;
}

bool is_onnx_file(const std::string& path) {
  try {
    return looks_like_onnx(read_all(path));
  } catch (const std::exception&) {
    return false;
  }
}

OnnxFileInfo read_onnx_info(const std::string& path) {
  const std::string bytes = read_all(path);
  if (!looks_like_onnx(bytes)) throw std::runtime_error(path + ": not an ONNX model (no well-formed ModelProto with a graph)");
  OnnxFileInfo info;
  Field f;
  for (PbReader r(bytes); r.next(f);) {
    if (f.number == 1 && f.wire == 0) info.ir_version = static_cast<int64_t>(f.varint);
    if (f.number == 2 && f.wire == 2) info.producer = std::string(f.bytes);
    if (f.number == 7 && f.wire == 2) read_graph(f.bytes, info);
    if (f.number == 14 && f.wire == 2) info.metadata.insert(read_entry(f.bytes));
  }
  return info;
}

}  // namespace auxft::exporting
