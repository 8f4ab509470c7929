#include "core/npy.h"

#include <cstdio>
#include <cstring>
#include <fstream>
#include <stdexcept>

#include "core/npy_header.h"
#include "util/atomic_file.h"

namespace auxft {
namespace {

[[noreturn]] void npy_error(const std::string& path, const std::string& msg) {
  throw std::runtime_error("npy: " + path + ": " + msg);
}

const char* descr_of(DType dt) {
  switch (dt) {
    case DType::f32: return "<f4";
    case DType::f64: return "<f8";
    case DType::i64: return "<i8";
  }
  return "";
}

}  // namespace

void save_npy(const std::string& path, const Tensor& t) {
  Tensor c = t.contiguous_copy();
  std::string shape = "(";
  for (size_t i = 0; i < c.shape().size(); ++i) {
    shape += std::to_string(c.shape()[i]);
    if (c.shape().size() == 1 || i + 1 < c.shape().size()) shape += ",";
    if (i + 1 < c.shape().size()) shape += " ";
  }
  shape += ")";
  std::string header = std::string("{'descr': '") + descr_of(c.dtype()) +
                       "', 'fortran_order': False, 'shape': " + shape + ", }";
  // magic(6) + version(2) + len(2) + header + '\n' padded to a multiple of 64.
  size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header += '\n';
  const char magic[] = "\x93NUMPY\x01\x00";
  const auto len = static_cast<uint16_t>(header.size());
  const char len_bytes[2] = {static_cast<char>(len & 0xff), static_cast<char>(len >> 8)};  // little-endian
  const std::string_view parts[] = {
      {magic, 8}, {len_bytes, 2}, header,
      {static_cast<const char*>(c.raw_data()), static_cast<size_t>(c.numel()) * dtype_size(c.dtype())}};
  // The one write path (temp file + rename); a full disk reads "<errno text> writing <path>".
  util::write_file_atomic_parts(path, parts);
}

namespace {

// magic(6) + major + minor version, then the header length: 2 bytes
// (version 1.0) or 4 (2.0, 3.0), little-endian. numpy reads no other version.
uint32_t read_header_length(std::ifstream& f, const std::string& path) {
  unsigned char magic[8];
  if (!f.read(reinterpret_cast<char*>(magic), 8) || std::memcmp(magic, "\x93NUMPY", 6) != 0)
    npy_error(path, "not a .npy file");
  const int major = magic[6], minor = magic[7];
  if (major < 1 || major > 3 || minor != 0)
    npy_error(path, "unsupported format version " + std::to_string(major) + "." + std::to_string(minor) +
                        " (1.0, 2.0 or 3.0)");
  unsigned char len[4] = {0, 0, 0, 0};
  if (!f.read(reinterpret_cast<char*>(len), major == 1 ? 2 : 4)) npy_error(path, "truncated header");
  return uint32_t{len[0]} | uint32_t{len[1]} << 8 | uint32_t{len[2]} << 16 | uint32_t{len[3]} << 24;
}

DType dtype_of(const std::string& path, const std::string& descr) {
  if (descr == "<f4") return DType::f32;
  if (descr == "<f8") return DType::f64;
  if (descr == "<i8") return DType::i64;
  npy_error(path, "unsupported dtype '" + descr + "' (want <f4, <f8 or <i8)");
}

}  // namespace

Tensor load_npy(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) npy_error(path, "cannot open");
  const uint32_t hlen = read_header_length(f, path);
  if (hlen > (1u << 20)) npy_error(path, "header of " + std::to_string(hlen) + " bytes, at most 1048576");
  std::string header(hlen, '\0');
  if (!f.read(header.data(), hlen)) npy_error(path, "truncated header");
  NpyHeader h;
  try {
    h = parse_npy_header(header);
  } catch (const std::invalid_argument& e) {
    npy_error(path, e.what());
  }
  const DType dt = dtype_of(path, h.descr);
  if (h.fortran_order) npy_error(path, "Fortran order is not supported");
  const Shape shape(h.shape.begin(), h.shape.end());
  // The shape must fit in the bytes left in the file before anything is
  // allocated from it: "(99999999999999999999,)" or "(10**9, 10**9)" in a
  // damaged header is an error naming the file, not "stoll" or bad_alloc.
  const std::streamoff data_start = f.tellg();
  f.seekg(0, std::ios::end);
  const auto available = static_cast<uint64_t>(f.tellg() - data_start);
  f.seekg(data_start);
  uint64_t need = dtype_size(dt);
  for (const int64_t d : shape)
    need = d == 0 ? 0 : (need > available / static_cast<uint64_t>(d) ? available + 1 : need * static_cast<uint64_t>(d));
  if (need > available)
    npy_error(path, "truncated data: shape " + shape_str(shape) + " needs more than the " + std::to_string(available) +
                        " bytes after the header");
  Tensor t = Tensor::empty(shape, dt);
  const auto bytes = static_cast<std::streamsize>(t.numel() * dtype_size(dt));
  if (!f.read(static_cast<char*>(t.raw_data()), bytes))
    npy_error(path, "truncated data: expected " + std::to_string(bytes) + " bytes for shape " +
                        shape_str(shape));
  return t;
}

}  // namespace auxft
