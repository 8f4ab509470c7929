#include "core/npy.h"

#include <cstdio>
#include <cstring>
#include <fstream>
#include <regex>
#include <stdexcept>

#include "util/atomic_file.h"
#include "util/parse.h"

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

Tensor load_npy(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) npy_error(path, "cannot open");
  char magic[8];
  if (!f.read(magic, 8) || std::memcmp(magic, "\x93NUMPY", 6) != 0) npy_error(path, "not a .npy file");
  uint32_t hlen = 0;
  if (magic[6] == 1) {
    uint16_t l16;
    if (!f.read(reinterpret_cast<char*>(&l16), 2)) npy_error(path, "truncated header");
    hlen = l16;
  } else if (magic[6] == 2 || magic[6] == 3) {
    if (!f.read(reinterpret_cast<char*>(&hlen), 4)) npy_error(path, "truncated header");
  } else {
    npy_error(path, "unsupported format version " + std::to_string(int(magic[6])));
  }
  if (hlen > (1u << 20)) npy_error(path, "header too large");
  std::string header(hlen, '\0');
  if (!f.read(header.data(), hlen)) npy_error(path, "truncated header");
  std::smatch m;
  if (!std::regex_search(header, m, std::regex("'descr':\\s*'([^']*)'")))
    npy_error(path, "header has no descr");
  std::string descr = m[1];
  DType dt;
  if (descr == "<f4") dt = DType::f32;
  else if (descr == "<f8") dt = DType::f64;
  else if (descr == "<i8") dt = DType::i64;
  else npy_error(path, "unsupported dtype '" + descr + "' (want <f4, <f8 or <i8)");
  if (!std::regex_search(header, m, std::regex("'fortran_order':\\s*(True|False)")))
    npy_error(path, "header has no fortran_order");
  if (m[1] == "True") npy_error(path, "Fortran order is not supported");
  if (!std::regex_search(header, m, std::regex("'shape':\\s*\\(([^)]*)\\)")))
    npy_error(path, "header has no shape");
  Shape shape;
  std::string dims = m[1];
  std::regex num("\\d+");
  // The shape must fit in the bytes left in the file before anything is
  // allocated from it: "(99999999999999999999,)" or "(10**9, 10**9)" in a
  // damaged header is an error naming the file, not "stoll" or bad_alloc.
  const std::streamoff data_start = f.tellg();
  f.seekg(0, std::ios::end);
  const auto available = static_cast<uint64_t>(f.tellg() - data_start);
  f.seekg(data_start);
  uint64_t need = dtype_size(dt);
  for (auto it = std::sregex_iterator(dims.begin(), dims.end(), num); it != std::sregex_iterator(); ++it) {
    int64_t d = 0;
    try {
      d = util::parse_int64(it->str(), "shape dimension");
    } catch (const std::exception& e) {
      npy_error(path, e.what());
    }
    need = d == 0 ? 0 : (need > available / static_cast<uint64_t>(d) ? available + 1 : need * static_cast<uint64_t>(d));
    shape.push_back(d);
  }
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
