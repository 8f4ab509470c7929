// SHA-256 (FIPS 180-4) of a byte buffer or a file, as lower-case hex. Used to
// fingerprint oracle weights, so that a feature cache made with one
// checkpoint is never read as if it came from another (oracle/oracle_cache.h).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace auxft::util {

class Sha256 {
 public:
  Sha256();
  void update(const void* data, size_t n);
  std::string hex_digest();  // finalises; the object is then spent

 private:
  void block(const uint8_t* p);
  uint32_t h_[8];
  uint8_t buf_[64];
  size_t buf_len_ = 0;
  uint64_t total_ = 0;
};

std::string sha256_hex(const void* data, size_t n);
// Throws std::runtime_error naming the file if it cannot be read.
std::string sha256_file(const std::string& path);

}  // namespace auxft::util
