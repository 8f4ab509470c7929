// util/threads.h (the one bound on --threads / --workers and the library
// thread counts) and util/parse.h (number parsing whose errors name what was
// read and the text, instead of "stoll" / "map::at").
#include <gtest/gtest.h>

#include <map>
#include <stdexcept>
#include <string>

#include "util/parse.h"
#include "util/threads.h"
#include "tests/support/error_message.h"

namespace auxft::util {
namespace {

TEST(ThreadCount, BoundsAreZeroToMax) {
  EXPECT_EQ(kMaxThreads, 256);
  EXPECT_EQ(thread_count_error(int64_t{0}), "");
  EXPECT_EQ(thread_count_error(int64_t{1}), "");
  EXPECT_EQ(thread_count_error(int64_t{256}), "");
  EXPECT_EQ(thread_count_error(int64_t{257}), "257 is out of range: must be between 0 and 256");
  EXPECT_EQ(thread_count_error(int64_t{100000}), "100000 is out of range: must be between 0 and 256");
  EXPECT_EQ(thread_count_error(int64_t{-1}), "-1 is out of range: must be between 0 and 256");
}

TEST(ThreadCount, TextFormAsTheCommandLineGivesIt) {
  EXPECT_EQ(thread_count_error(std::string_view("8")), "");
  EXPECT_EQ(thread_count_error(std::string_view("100000")), "100000 is out of range: must be between 0 and 256");
  EXPECT_EQ(thread_count_error(std::string_view("99999999999999999999")),
            "99999999999999999999 is out of range: must be between 0 and 256");
  EXPECT_EQ(thread_count_error(std::string_view("abc")), "'abc' is not an integer");
  EXPECT_EQ(thread_count_error(std::string_view("4x")), "'4x' is not an integer");
  EXPECT_EQ(thread_count_error(std::string_view("")), "'' is not an integer");
}

TEST(ThreadCount, CheckedThrowsNamingWhatAndClampStaysInRange) {
  EXPECT_EQ(checked_thread_count(0, "--workers"), 0);
  EXPECT_EQ(checked_thread_count(256, "--workers"), 256);
  EXPECT_EQ(auxft::testing::error_message<std::invalid_argument>([] { checked_thread_count(100000, "--workers"); }),
            "--workers 100000 is out of range: must be between 0 and 256");
  // 2^32 + 2 would narrow to 2 through a plain int cast.
  EXPECT_THROW(checked_thread_count((int64_t{1} << 32) + 2, "w"), std::invalid_argument);
  EXPECT_EQ(clamp_thread_count(100000), 256);
  EXPECT_EQ(clamp_thread_count(0), 1);
  EXPECT_EQ(clamp_thread_count(-5), 1);
  EXPECT_EQ(clamp_thread_count(7), 7);
}

TEST(Parse, IntegersWholeTextOnly) {
  EXPECT_EQ(parse_int64("640", "imgsz"), 640);
  EXPECT_EQ(parse_int64("-3", "x"), -3);
  EXPECT_EQ(parse_int64("9223372036854775807", "x"), INT64_MAX);
  EXPECT_EQ(auxft::testing::error_message<std::invalid_argument>([] { parse_int64("12x", "w.safetensors: metadata 'imgsz'"); }),
            "w.safetensors: metadata 'imgsz': '12x' is not an integer");
  EXPECT_EQ(auxft::testing::error_message<std::invalid_argument>([] { parse_int64("", "--shots"); }), "--shots: '' is not an integer");
  EXPECT_THROW(parse_int64(" 1", "x"), std::invalid_argument);
  EXPECT_THROW(parse_int64("1.5", "x"), std::invalid_argument);
  EXPECT_EQ(auxft::testing::error_message<std::out_of_range>([] { parse_int64("9223372036854775808", "nc"); }),
            "nc: '9223372036854775808' is out of the 64-bit integer range");
  EXPECT_EQ(parse_int("-7", "x"), -7);
  EXPECT_EQ(auxft::testing::error_message<std::out_of_range>([] { parse_int("3000000000", "--shots"); }),
            "--shots: '3000000000' is out of range: must be between -2147483648 and 2147483647");
  EXPECT_EQ(auxft::testing::error_message<std::out_of_range>([] { parse_int64_in("0", 1, 10, "--shots"); }),
            "--shots: '0' is out of range: must be between 1 and 10");
  EXPECT_EQ(parse_uint64("18446744073709551615", "id"), UINT64_MAX);
  EXPECT_EQ(auxft::testing::error_message<std::invalid_argument>([] { parse_uint64("-1", "auxft.names key"); }),
            "auxft.names key: '-1' is not a non-negative integer");
}

TEST(Parse, FloatsAndLookups) {
  EXPECT_DOUBLE_EQ(parse_double("1.5", "x"), 1.5);
  EXPECT_DOUBLE_EQ(parse_double("-2e-3", "x"), -2e-3);
  EXPECT_FLOAT_EQ(parse_float("10.25", "--box"), 10.25f);
  EXPECT_EQ(auxft::testing::error_message<std::invalid_argument>([] { parse_float("1,5", "--box '1,5,3,4' x0"); }),
            "--box '1,5,3,4' x0: '1,5' is not a number");
  EXPECT_THROW(parse_double("", "x"), std::invalid_argument);
  EXPECT_THROW(parse_double(" 1", "x"), std::invalid_argument);
  EXPECT_THROW(parse_double("1e999", "x"), std::out_of_range);
  EXPECT_THROW(parse_float("1e300", "x"), std::out_of_range);
  const std::map<std::string, std::string> meta{{"nc", "3"}};
  EXPECT_EQ(lookup(meta, "nc", "m.safetensors: metadata"), "3");
  EXPECT_EQ(auxft::testing::error_message<std::out_of_range>([&] { lookup(meta, "imgsz", "m.safetensors: metadata"); }),
            "m.safetensors: metadata: no 'imgsz'");
}

}  // namespace
}  // namespace auxft::util
