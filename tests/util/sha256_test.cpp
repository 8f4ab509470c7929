// SHA-256 against the FIPS 180-4 / NIST example vectors, in one and in many
// odd-sized updates, and of a file.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <string>

#include "util/sha256.h"

namespace auxft::util {
namespace {

TEST(Sha256, NistVectors) {
  EXPECT_EQ(sha256_hex("", 0), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc", 3), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  const std::string two_blocks = "abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq";  // 56 bytes
  EXPECT_EQ(sha256_hex(two_blocks.data(), two_blocks.size()),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  const std::string million(1000000, 'a');
  EXPECT_EQ(sha256_hex(million.data(), million.size()),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  // The same message fed in pieces of 1, 2, ..., 127 bytes.
  Sha256 h;
  size_t pos = 0;
  for (size_t step = 1; pos < million.size(); step = step % 127 + 1) {
    const size_t n = std::min(step, million.size() - pos);
    h.update(million.data() + pos, n);
    pos += n;
  }
  EXPECT_EQ(h.hex_digest(), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

TEST(Sha256, File) {
  const std::string path = ::testing::TempDir() + "/sha256_test_abc.txt";
  std::ofstream(path, std::ios::binary) << "abc";
  EXPECT_EQ(sha256_file(path), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  std::remove(path.c_str());
  EXPECT_THROW(sha256_file(path), std::runtime_error);
}

}  // namespace
}  // namespace auxft::util
