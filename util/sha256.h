// SHA-256 of a byte buffer or a file, as lower-case hex, computed by OpenSSL's
// libcrypto (EVP; Debian's libssl-dev). Used to fingerprint model and oracle
// weights, so that a feature cache or a prototype store made with one
// checkpoint is never read as if it came from another (oracle/oracle_cache.h).
#pragma once

#include <cstddef>
#include <memory>
#include <string>

struct evp_md_ctx_st;

namespace auxft::util {

class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(Sha256&&) noexcept;
  Sha256& operator=(Sha256&&) noexcept;
  void update(const void* data, size_t n);
  std::string hex_digest();  // finalises; the object is then spent

 private:
  struct CtxDeleter {
    void operator()(evp_md_ctx_st* ctx) const noexcept;
  };
  std::unique_ptr<evp_md_ctx_st, CtxDeleter> ctx_;
};

std::string sha256_hex(const void* data, size_t n);
// Throws std::runtime_error naming the file if it cannot be read.
std::string sha256_file(const std::string& path);

}  // namespace auxft::util
