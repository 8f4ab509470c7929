// The .npy reader against the format spec (numpy.lib.format, issue 15): the
// header dict parsed strictly (core/npy_header.h) and the version bytes
// checked. Each refused case below was accepted by the former regex reader
// (most read as a different shape), except the ones marked "kept".
#include "core/npy_header.h"

#include <gtest/gtest.h>

#include <fstream>
#include <string>

#include "core/npy.h"
#include "tests/support/error_message.h"
#include "tests/support/temp_dirs.h"

namespace auxft {
namespace {

using auxft::testing::error_message;

std::string header_error(const std::string& dict) {
  return error_message<std::invalid_argument>([&] { parse_npy_header(dict); });
}

TEST(NpyHeader, ReadsWhatNumpyWrites) {
  NpyHeader h = parse_npy_header("{'descr': '<f4', 'fortran_order': False, 'shape': (2, 3), }          \n");
  EXPECT_EQ(h.descr, "<f4");
  EXPECT_FALSE(h.fortran_order);
  EXPECT_EQ(h.shape, (std::vector<int64_t>{2, 3}));
  // Any key order, a scalar, no trailing comma, double quotes, Python 2 longs.
  h = parse_npy_header("{'shape': (), 'fortran_order': True, 'descr': '<f8'}");
  EXPECT_EQ(h.descr, "<f8");
  EXPECT_TRUE(h.fortran_order);
  EXPECT_TRUE(h.shape.empty());
  h = parse_npy_header(R"({"descr": "<i8", "fortran_order": False, "shape": (3,)})");
  EXPECT_EQ(h.shape, (std::vector<int64_t>{3}));
  EXPECT_EQ(parse_npy_header("{'descr': '<f4', 'fortran_order': False, 'shape': (3L, 4L), }").shape,
            (std::vector<int64_t>{3, 4}));
  EXPECT_EQ(parse_npy_header("{'descr':'<f4','fortran_order':False,'shape':(0,5)}").shape,
            (std::vector<int64_t>{0, 5}));
}

TEST(NpyHeader, RefusesWhatIsNotTheSpecsDict) {
  const std::string d = "'descr': '<f4', 'fortran_order': False";
  EXPECT_EQ(header_error(d + ", 'shape': (3,)"), "header: the header is not a dict (no '{')");
  EXPECT_EQ(header_error("{" + d + ", 'shape': (3,)"), "header: no ',' or '}' after the value of 'shape'");
  EXPECT_EQ(header_error("{" + d + ", 'shape': (3,)} x"), "header: text after the dict's '}'");
  EXPECT_EQ(header_error("{" + d + ", 'shape': (3,), 'extra': 1}"),
            "header: unexpected key 'extra' (the keys are descr, fortran_order and shape)");
  EXPECT_EQ(header_error("{'descr': '<f8', " + d + ", 'shape': (3,)}"), "header: the key 'descr' appears twice");
  EXPECT_EQ(header_error("{" + d + "}"), "header: missing key 'shape'");  // kept
  EXPECT_EQ(header_error("{'descr': '<f4', 'fortran_order': Falsey, 'shape': (3,)}"),
            "header: fortran_order must be True or False");
  EXPECT_EQ(header_error("{'descr': [('a', '<f4')], 'fortran_order': False, 'shape': (3,)}"),
            "header: a structured dtype (a list descr) is not supported");
  EXPECT_EQ(header_error("{'descr': '<f4' 'fortran_order': False, 'shape': (3,)}"),
            "header: no ',' or '}' after the value of 'descr'");
}

TEST(NpyHeader, RefusesShapesThatAreNotTuplesOfNonNegativeInts) {
  auto with_shape = [](const std::string& shape) {
    return header_error("{'descr': '<f4', 'fortran_order': False, 'shape': " + shape + ", }");
  };
  EXPECT_EQ(with_shape("(2.5,)"), "header: shape (2.5,): a dimension must be a non-negative integer");  // read as 2x5
  EXPECT_EQ(with_shape("(2, -3)"), "header: shape (2, -3): a dimension must be a non-negative integer");  // as 2x3
  EXPECT_EQ(with_shape("(1e3,)"), "header: shape (1e3,): a dimension must be a non-negative integer");
  EXPECT_EQ(with_shape("(2 3)"), "header: shape (2 3): expected ',' or ')' after a dimension");
  EXPECT_EQ(with_shape("(3)"), "header: shape (3) is an int, not a tuple (write (n,))");
  EXPECT_EQ(with_shape("[3]"), "header: the shape is not a tuple");
  EXPECT_EQ(with_shape("(3,"), "header: the shape's tuple is not closed");
  // Dimension count and element count (a 0 does not keep the strides from overflowing).
  std::string many = "(";
  for (int i = 0; i < 65; ++i) many += "1,";
  EXPECT_EQ(with_shape(many + ")"), "header: shape " + many + ") has 65 dimensions, at most 64");
  EXPECT_EQ(with_shape("(0, 4294967296, 4294967296)"),
            "header: shape (0, 4294967296, 4294967296): the element count overflows 64 bits");
  EXPECT_EQ(with_shape("(99999999999999999999,)"),  // kept
            "shape dimension: '99999999999999999999' is out of the 64-bit integer range");
  EXPECT_EQ(with_shape("(3037000499, 3037000499)"), "");  // 9.2e18 elements fit int64 (the file size check follows)
}

// A .npy file: magic, version, the header length in 2 or 4 little-endian bytes, the dict, the data.
std::string npy_file(int major, int minor, const std::string& dict, const std::string& data) {
  std::string header = dict + "\n";
  std::string out = std::string("\x93NUMPY", 6) + static_cast<char>(major) + static_cast<char>(minor);
  const uint32_t n = static_cast<uint32_t>(header.size());
  for (int b = 0; b < (major == 1 ? 2 : 4); ++b) out += static_cast<char>((n >> (8 * b)) & 0xff);
  return out + header + data;
}

TEST(NpyHeader, LoadChecksTheVersionAndReadsEachLengthField) {
  const std::string path = (auxft::testing::process_temp_dir("npy_header") / "x.npy").string();
  const std::string dict = "{'descr': '<f4', 'fortran_order': False, 'shape': (2,), }";
  const float values[2] = {1.5f, -2.0f};
  const std::string data(reinterpret_cast<const char*>(values), sizeof values);
  for (int major : {1, 2, 3}) {
    std::ofstream(path, std::ios::binary) << npy_file(major, 0, dict, data);
    const Tensor t = load_npy(path);
    EXPECT_EQ(t.to_vector(), (std::vector<double>{1.5, -2.0})) << "version " << major;
  }
  std::ofstream(path, std::ios::binary) << npy_file(1, 1, dict, data);
  EXPECT_EQ(error_message([&] { load_npy(path); }),
            "npy: " + path + ": unsupported format version 1.1 (1.0, 2.0 or 3.0)");
  std::ofstream(path, std::ios::binary) << npy_file(4, 0, dict, data);  // kept
  EXPECT_EQ(error_message([&] { load_npy(path); }),
            "npy: " + path + ": unsupported format version 4.0 (1.0, 2.0 or 3.0)");
  const std::string f4 = "{'descr': '<f4', 'fortran_order': False, ";
  const std::string f4_big = "{'descr': '>f4', 'fortran_order': False, ";
  std::ofstream(path, std::ios::binary) << npy_file(1, 0, f4 + "'shape': (2.5,)}", data);
  EXPECT_EQ(error_message([&] { load_npy(path); }),
            "npy: " + path + ": header: shape (2.5,): a dimension must be a non-negative integer");
  std::ofstream(path, std::ios::binary) << npy_file(1, 0, f4_big + "'shape': (2,)}", data);
  EXPECT_EQ(error_message([&] { load_npy(path); }),
            "npy: " + path + ": unsupported dtype '>f4' (want <f4, <f8 or <i8)");  // kept
}

}  // namespace
}  // namespace auxft
