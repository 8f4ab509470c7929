// Library readers fed a damaged file: the error names the file or key and the
// bad text, instead of the standard library's bare "stoll" / "stoul" / "stoi"
// (or a std::bad_alloc from sizing something with the bad number).
#include <gtest/gtest.h>

#include <fstream>

#include "core/npy.h"
#include "tests/support/data_test_util.h"
#include "nn/dinov2.h"
#include "nn/yolo/yolov8_io.h"
#include "tests/support/error_message.h"

namespace auxft::data {
namespace {

namespace fs = std::filesystem;
using testing::fresh_dir;

// A version-1 .npy file with the given header dict and `data_bytes` zero bytes.
fs::path write_npy(const fs::path& p, const std::string& dict, size_t data_bytes) {
  std::string header = dict;
  while ((10 + header.size() + 1) % 64 != 0) header += ' ';
  header += '\n';
  std::ofstream f(p, std::ios::binary);
  f.write("\x93NUMPY\x01\x00", 8);
  const uint16_t len = static_cast<uint16_t>(header.size());
  f.write(reinterpret_cast<const char*>(&len), 2);
  f << header << std::string(data_bytes, '\0');
  return p;
}

TEST(RawMessages, NpyShapeOutOfRangeOrLargerThanTheFileNamesTheFile) {
  const fs::path dir = fresh_dir();
  const fs::path huge = write_npy(dir / "huge.npy", "{'descr': '<f4', 'fortran_order': False, 'shape': (99999999999999999999,), }", 8);
  EXPECT_EQ(auxft::testing::error_message([&] { load_npy(huge.string()); }),
            "npy: " + huge.string() + ": shape dimension: '99999999999999999999' is out of the 64-bit integer range");
  const fs::path big = write_npy(dir / "big.npy", "{'descr': '<f4', 'fortran_order': False, 'shape': (1000000000, 1000000000), }", 8);
  EXPECT_EQ(auxft::testing::error_message([&] { load_npy(big.string()); }),
            "npy: " + big.string() + ": truncated data: shape [1000000000, 1000000000] needs more than the 8 bytes after the header");
  const fs::path ok = write_npy(dir / "ok.npy", "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 0), }", 0);
  EXPECT_EQ(load_npy(ok.string()).numel(), 0);
}

TEST(RawMessages, NamesJsonWithABadClassIdSaysSo) {
  EXPECT_EQ(auxft::testing::error_message([] { nn::parse_names_json(R"({"0": "cat", "dog": "dog"})"); }),
            "auxft.names: class id: 'dog' is not an integer");
  EXPECT_EQ(auxft::testing::error_message([] { nn::parse_names_json(R"({"99999999999": "x"})"); }),
            "auxft.names: class id: '99999999999' is out of range: must be between 0 and 999999");
  EXPECT_EQ(nn::parse_names_json(R"({"1": "b", "0": "a"})"), (std::vector<std::string>{"a", "b"}));
}

// Found by fuzz_checkpoint_meta: a bad key escaped as std::invalid_argument /
// std::out_of_range (logic errors), where every other bad-data case is a runtime_error.
TEST(RawMessages, NamesJsonBadClassIdIsARuntimeError) {
  EXPECT_THROW(nn::parse_names_json(R"({"dog": "a"})"), std::runtime_error);
  EXPECT_THROW(nn::parse_names_json(R"({"99999999999": "a"})"), std::runtime_error);
  EXPECT_THROW(nn::parse_names_json(R"({"-1": "a"})"), std::runtime_error);
}

TEST(RawMessages, DinoLayerIndexOutOfRangeNamesTheTensor) {
  const nn::NamedTensors entries{{"encoder.layer.99999999999.layer_scale1.lambda1", Tensor::zeros({4})}};
  EXPECT_EQ(auxft::testing::error_message([&] { nn::dinov2_to_hub_names(entries, nullptr); }),
            "DINOv2 weights: layer index of 'encoder.layer.99999999999.layer_scale1.lambda1': '99999999999' is out of "
            "range: must be between -2147483648 and 2147483647");
}

}  // namespace
}  // namespace auxft::data
