// safetensors reader and writer (see nn/safetensors.h).
#include "nn/safetensors.h"

#include "core/float16.h"
#include "util/atomic_file.h"

#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>

namespace auxft::nn {

static_assert(std::endian::native == std::endian::little, "safetensors I/O assumes a little-endian host");

namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw std::runtime_error("safetensors: " + path + ": " + what);
}

// Element size of a file dtype we can read, 0 for any other.
size_t file_dtype_size(const std::string& dt) {
  if (dt == "F32") return 4;
  if (dt == "F16" || dt == "BF16") return 2;
  if (dt == "F64" || dt == "I64") return 8;
  return 0;
}

struct Entry {
  std::string name, dtype;
  Shape shape;
  uint64_t begin, end;
};

uint64_t get_u64(const nlohmann::json& j, const std::string& path, const std::string& what) {
  if (!j.is_number_unsigned() && !(j.is_number_integer() && j.get<int64_t>() >= 0))
    fail(path, what + " is not a non-negative integer");
  return j.get<uint64_t>();
}

// safetensors' own rule (its validate()): sorted by offset, the tensors tile
// the data section exactly, from byte 0 to its end, with no gap and nothing after.
void check_contiguous(const std::string& path, const std::vector<Entry>& sorted, uint64_t data_size) {
  uint64_t expected = 0;
  for (const Entry& e : sorted) {
    if (e.begin != expected)
      fail(path, "tensor '" + e.name + "': data_offsets [" + std::to_string(e.begin) + ", " + std::to_string(e.end) +
                     "] leave a gap: the data of the tensors must be contiguous, this one starting at byte " +
                     std::to_string(expected));
    expected = e.end;
  }
  if (expected != data_size)
    fail(path, std::to_string(data_size - expected) + " bytes after the last tensor's data (the data section has " +
                   std::to_string(data_size) + " bytes, the tensors use " + std::to_string(expected) + ")");
}

}  // namespace

const Tensor* SafetensorsFile::find(const std::string& name) const {
  for (const auto& [n, t] : tensors)
    if (n == name) return &t;
  return nullptr;
}

SafetensorsFile read_safetensors(const std::string& path, DType float_dtype) {
  if (float_dtype != DType::f32 && float_dtype != DType::f64)
    throw std::invalid_argument("read_safetensors: float_dtype must be f32 or f64");
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) fail(path, "cannot open the file");
  const auto file_size = static_cast<uint64_t>(in.tellg());
  if (file_size < 8) fail(path, "truncated file: " + std::to_string(file_size) + " bytes, no header length");
  in.seekg(0);
  unsigned char len_bytes[8];
  in.read(reinterpret_cast<char*>(len_bytes), 8);
  uint64_t header_len = 0;
  for (int i = 7; i >= 0; --i) header_len = (header_len << 8) | len_bytes[i];
  if (header_len > kMaxSafetensorsHeaderBytes)  // safetensors' own MAX_HEADER_SIZE, before the header is allocated
    fail(path, "corrupt header: header length " + std::to_string(header_len) + " exceeds the safetensors limit of " +
                   std::to_string(kMaxSafetensorsHeaderBytes) + " bytes");
  if (header_len > file_size - 8)
    fail(path, "corrupt header: header length " + std::to_string(header_len) + " exceeds the file size " +
                   std::to_string(file_size) + " (truncated or not a safetensors file)");
  if (header_len < 2) fail(path, "corrupt header: header length " + std::to_string(header_len) + " is too small");
  std::string header(header_len, '\0');
  in.read(header.data(), static_cast<std::streamsize>(header_len));
  if (!in) fail(path, "cannot read the header");
  const uint64_t data_size = file_size - 8 - header_len;

  const nlohmann::json j = nlohmann::json::parse(header, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) fail(path, "corrupt header: malformed JSON");
  if (!j.is_object()) fail(path, "corrupt header: the JSON header is not an object");

  SafetensorsFile out;
  std::vector<Entry> entries;
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& name = it.key();
    const nlohmann::json& v = it.value();
    if (name == "__metadata__") {
      if (!v.is_object()) fail(path, "__metadata__ is not an object");
      for (auto m = v.begin(); m != v.end(); ++m) {
        if (!m.value().is_string()) fail(path, "__metadata__ value of '" + m.key() + "' is not a string");
        out.metadata[m.key()] = m.value().get<std::string>();
      }
      continue;
    }
    const std::string where = "tensor '" + name + "'";
    if (!v.is_object()) fail(path, where + ": entry is not an object");
    if (!v.contains("dtype") || !v["dtype"].is_string()) fail(path, where + ": missing or non-string dtype");
    if (!v.contains("shape") || !v["shape"].is_array()) fail(path, where + ": missing or non-array shape");
    if (!v.contains("data_offsets") || !v["data_offsets"].is_array() || v["data_offsets"].size() != 2)
      fail(path, where + ": data_offsets must be an array [begin, end]");
    Entry e;
    e.name = name;
    e.dtype = v["dtype"].get<std::string>();
    const size_t esize = file_dtype_size(e.dtype);
    if (esize == 0)
      fail(path, where + ": unknown or unsupported dtype '" + e.dtype + "' (readable: F32, F16, BF16, F64, I64)");
    // numel, guarding against overflow: any tensor larger than the data is an error anyway.
    uint64_t numel = 1;
    for (const auto& d : v["shape"]) {
      const uint64_t n = get_u64(d, path, where + ": a shape entry");
      if (n != 0 && numel > std::numeric_limits<uint64_t>::max() / 16 / n) fail(path, where + ": shape is too large");
      numel *= n;
      e.shape.push_back(static_cast<int64_t>(n));
    }
    e.begin = get_u64(v["data_offsets"][0], path, where + ": data_offsets[0]");
    e.end = get_u64(v["data_offsets"][1], path, where + ": data_offsets[1]");
    if (e.end < e.begin)
      fail(path, where + ": data_offsets [" + std::to_string(e.begin) + ", " + std::to_string(e.end) + "] are reversed");
    if (e.end > data_size)
      fail(path, where + ": data_offsets [" + std::to_string(e.begin) + ", " + std::to_string(e.end) +
                     "] are out of range: the data section has " + std::to_string(data_size) +
                     " bytes (truncated file?)");
    if (e.end - e.begin != numel * esize)
      fail(path, where + ": " + std::to_string(e.end - e.begin) + " bytes of data for shape " + shape_str(e.shape) +
                     " " + e.dtype + " (expected " + std::to_string(numel * esize) + ")");
    entries.push_back(std::move(e));
  }
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
    return a.begin != b.begin ? a.begin < b.begin : a.end < b.end;
  });
  for (size_t i = 1; i < entries.size(); ++i)
    if (entries[i].begin < entries[i - 1].end)
      fail(path, "tensors '" + entries[i - 1].name + "' and '" + entries[i].name + "' have overlapping data");
  check_contiguous(path, entries, data_size);

  std::vector<unsigned char> buf;
  for (const Entry& e : entries) {
    buf.resize(e.end - e.begin);
    in.seekg(static_cast<std::streamoff>(8 + header_len + e.begin));
    in.read(reinterpret_cast<char*>(buf.data()), static_cast<std::streamsize>(buf.size()));
    if (!in) fail(path, "tensor '" + e.name + "': cannot read its data");
    Tensor t;
    // memcpy from an empty vector's null data() is UB even for 0 bytes: zero-size tensors skip it.
    const auto copy_raw = [&buf](void* dst) {
      if (!buf.empty()) std::memcpy(dst, buf.data(), buf.size());
    };
    if (e.dtype == "I64") {
      t = Tensor::empty(e.shape, DType::i64);
      copy_raw(t.raw_data());
    } else {
      const int64_t n = numel_of(e.shape);
      Tensor src;
      if (e.dtype == "F32") {
        src = Tensor::empty(e.shape, DType::f32);
        copy_raw(src.raw_data());
      } else if (e.dtype == "F64") {
        src = Tensor::empty(e.shape, DType::f64);
        copy_raw(src.raw_data());
      } else {
        src = Tensor::empty(e.shape, DType::f32);
        float* d = src.data<float>();
        const bool half = e.dtype == "F16";
        for (int64_t i = 0; i < n; ++i) {
          uint16_t h;
          std::memcpy(&h, buf.data() + 2 * i, 2);
          d[i] = half ? core::half_to_float(h) : core::bf16_to_float(h);
        }
      }
      t = src.dtype() == float_dtype ? src : src.to(float_dtype);
    }
    t.set_name(e.name);
    out.tensors.emplace_back(e.name, t);
  }
  return out;
}

void write_safetensors(const std::string& path, const NamedTensors& tensors,
                       const std::map<std::string, std::string>& metadata) {
  nlohmann::ordered_json header = nlohmann::ordered_json::object();
  if (!metadata.empty()) {
    nlohmann::ordered_json m = nlohmann::ordered_json::object();
    for (const auto& [k, v] : metadata) m[k] = v;
    header["__metadata__"] = m;
  }
  std::set<std::string> names;
  std::vector<Tensor> data;
  uint64_t offset = 0;
  for (const auto& [name, t] : tensors) {
    if (name == "__metadata__" || !names.insert(name).second)
      fail(path, "duplicate or reserved tensor name '" + name + "'");
    const char* dt = t.dtype() == DType::f32 ? "F32" : t.dtype() == DType::f64 ? "F64" : "I64";
    const Tensor c = t.is_contiguous() ? t : t.contiguous_copy();
    const uint64_t bytes = static_cast<uint64_t>(c.numel()) * dtype_size(c.dtype());
    header[name] = {{"dtype", dt}, {"shape", c.shape()}, {"data_offsets", {offset, offset + bytes}}};
    offset += bytes;
    data.push_back(c);
  }
  std::string h = header.dump();
  h.append((8 - h.size() % 8) % 8, ' ');  // align the data section to 8 bytes

  unsigned char len_bytes[8];
  const uint64_t n = h.size();
  for (int i = 0; i < 8; ++i) len_bytes[i] = static_cast<unsigned char>(n >> (8 * i));
  std::vector<std::string_view> parts{std::string_view(reinterpret_cast<const char*>(len_bytes), 8), h};
  for (const Tensor& c : data)
    parts.emplace_back(static_cast<const char*>(c.raw_data()), static_cast<size_t>(c.numel()) * dtype_size(c.dtype()));
  // The one write path: a full or read-only disk reads "<errno text> writing <path>", no temp file stays.
  util::write_file_atomic_parts(path, parts);
}

void save_weights(const Module& m, const std::string& path, const std::map<std::string, std::string>& metadata) {
  write_safetensors(path, m.state_dict(), metadata);
}

std::map<std::string, std::string> load_weights(Module& m, const std::string& path, LoadMode mode,
                                                LoadReport* report) {
  SafetensorsFile f = read_safetensors(path);
  LoadReport r = m.load_state_dict(f.tensors, mode, path);
  if (report) *report = std::move(r);
  return f.metadata;
}

}  // namespace auxft::nn
