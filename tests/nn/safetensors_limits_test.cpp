// safetensors' own validity rules (issue 15), each broken once: the header at
// most 100 MB (refused before it is allocated), the tensors' data contiguous
// from byte 0 to the end of the file (no gap, no trailing bytes), offsets in
// range and not overlapping, shape x dtype size equal to the byte range, a
// known dtype, well-formed JSON. Every error names the file.
#include <gtest/gtest.h>

#include <fstream>
#include <string>
#include <vector>

#include "nn/safetensors.h"
#include "tests/support/temp_dirs.h"

namespace auxft::nn {
namespace {

std::string write_raw(const std::string& name, uint64_t header_len, const std::string& header, const std::string& data) {
  const std::string path =
      (auxft::testing::process_temp_dir("auxft_safetensors_limits") / (name + ".safetensors")).string();
  std::string out(8, '\0');
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((header_len >> (8 * i)) & 0xff);
  std::ofstream(path, std::ios::binary) << out << header << data;
  return path;
}
std::string write_file(const std::string& name, const std::string& header, const std::string& data) {
  return write_raw(name, header.size(), header, data);
}

std::string read_error(const std::string& path) {
  try {
    read_safetensors(path);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

const std::string k4Bytes(4, '\x01'), k8Bytes(8, '\x01');

TEST(SafetensorsLimits, HeaderOver100MBIsRefusedBeforeItIsRead) {
  const std::string p = write_raw("huge_header", 100'000'001, "{}", "");
  EXPECT_EQ(read_error(p), "safetensors: " + p +
                               ": corrupt header: header length 100000001 exceeds the safetensors limit of 100000000 bytes");
}

TEST(SafetensorsLimits, DataMustStartAtByteZero) {
  const std::string p = write_file("late_start", R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})", k8Bytes);
  EXPECT_EQ(read_error(p), "safetensors: " + p +
                               ": tensor 'a': data_offsets [4, 8] leave a gap: the data of the tensors must be "
                               "contiguous, this one starting at byte 0");
}

TEST(SafetensorsLimits, AGapBetweenTensorsIsRefused) {
  const std::string p = write_file(
      "gap", R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},"b":{"dtype":"F32","shape":[1],"data_offsets":[8,12]}})",
      k8Bytes + k4Bytes);
  EXPECT_EQ(read_error(p), "safetensors: " + p +
                               ": tensor 'b': data_offsets [8, 12] leave a gap: the data of the tensors must be "
                               "contiguous, this one starting at byte 4");
}

TEST(SafetensorsLimits, TrailingBytesAreRefused) {
  const std::string p = write_file("trailing", R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]}})", k4Bytes + "xy");
  EXPECT_EQ(read_error(p), "safetensors: " + p +
                               ": 2 bytes after the last tensor's data (the data section has 6 bytes, the tensors use 4)");
}

TEST(SafetensorsLimits, OverlapRangeShapeDtypeAndJsonAreRefused) {
  struct Case {
    const char* name;
    std::string header, data, needle;
  };
  const std::vector<Case> cases = {
      {"overlap",
       R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})",
       k8Bytes, "tensors 'a' and 'b' have overlapping data"},
      {"out_of_range", R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]}})", k4Bytes,
       "data_offsets [0, 8] are out of range: the data section has 4 bytes"},
      {"shape_vs_bytes", R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", k8Bytes,
       "8 bytes of data for shape [3] F32 (expected 12)"},
      {"dtype", R"({"a":{"dtype":"C64","shape":[1],"data_offsets":[0,8]}})", k8Bytes, "unknown or unsupported dtype 'C64'"},
      {"json", R"({"a":{"dtype":"F32",)", k4Bytes, "corrupt header: malformed JSON"},
      {"shape_overflow", R"({"a":{"dtype":"F32","shape":[4294967296,4294967296],"data_offsets":[0,4]}})", k4Bytes,
       "shape is too large"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const std::string p = write_file(c.name, c.header, c.data);
    const std::string err = read_error(p);
    EXPECT_EQ(err.rfind("safetensors: " + p + ": ", 0), 0u) << err;
    EXPECT_NE(err.find(c.needle), std::string::npos) << err;
  }
}

// The rules hold for a valid file with an empty tensor (begin == end) between others.
TEST(SafetensorsLimits, ContiguousFileWithAnEmptyTensorReads) {
  const std::string p = write_file("valid",
                                   R"({"a":{"dtype":"F32","shape":[1],"data_offsets":[0,4]},)"
                                   R"("e":{"dtype":"F32","shape":[0,5],"data_offsets":[4,4]},)"
                                   R"("b":{"dtype":"F32","shape":[1],"data_offsets":[4,8]}})",
                                   k8Bytes);
  const SafetensorsFile f = read_safetensors(p);
  ASSERT_EQ(f.tensors.size(), 3u);
  EXPECT_NE(f.find("e"), nullptr);
  EXPECT_EQ(f.find("e")->numel(), 0);
}

}  // namespace
}  // namespace auxft::nn
