// The checks of the CLI's numeric options (issue 15): every number a user
// types is refused at parse time, before it sizes an allocation or a thread
// pool, with the option, the value and the rule. CLI11 prefixes the option
// name, so `auxft detect --imgsz 100000` says
//   "--imgsz: 100000 is out of range: must be between 32 and 4096"
// and exits with CLI11's ValidationError code (105), like ThreadCount
// (apps/command.h). The checks read the option's text, so a value too large
// for the option's C++ type ("1e12", "100000000000") gets the same message
// instead of CLI11's "Could not convert".
#pragma once

#include <CLI/CLI.hpp>

#include <cstdint>
#include <string>

namespace auxft::apps {

// The bounds the commands share (docs/reliability.md, "Limits", "Command-line numbers").
inline constexpr int64_t kMinImageSize = 32, kMaxImageSize = 4096;  // train's --imgsz range too
inline constexpr int64_t kMaxBatch = 1024;
inline constexpr int64_t kMaxDetections = 100000;
inline constexpr int64_t kMaxLineWidth = 1000;
inline constexpr int64_t kMaxClassId = 9999;  // nn::kMaxClasses - 1
inline constexpr int64_t kMaxShots = 1000;
inline constexpr int64_t kMaxEpisodes = 1000000;
inline constexpr int64_t kMaxShardImages = 1000000;  // cache-oracle also bounds a shard at 4 GiB
inline constexpr int64_t kMaxPerObject = 1000000;  // images, frames, queries per object
inline constexpr int64_t kMaxFirstEpisode = 1000000000;  // plus kMaxEpisodes still fits an int

// An integer in [lo, hi]: "'abc' is not an integer", "-1 is out of range: must be between 1 and 1024".
CLI::Validator IntRange(int64_t lo, int64_t hi);

// A finite number in [lo, hi]: "nan is not a finite number", "2 is out of range: must be between 0 and 1".
CLI::Validator RealRange(double lo, double hi);

// A comma list ("1,5") of integers each in [lo, hi]; the message names the bad item.
CLI::Validator IntListRange(int64_t lo, int64_t hi);

// A network input size: an integer in [kMinImageSize, kMaxImageSize], rounded
// UP to a multiple of 32 (the largest YOLOv8 stride) with a warning on stderr,
// as ultralytics' check_imgsz does ("--imgsz 200 is not a multiple of 32:
// using 224"). A transform: the option receives the rounded value.
CLI::Validator StrideImageSize();

// The commands' usual integer option: its default shown in --help and
// IntRange(lo, hi) checked at parse time.
template <typename T>
CLI::Option* add_bounded_option(CLI::App& cmd, const std::string& name, T& value, const std::string& help, int64_t lo,
                                int64_t hi) {
  return cmd.add_option(name, value, help)->capture_default_str()->check(IntRange(lo, hi));
}

// The texts behind the validators, for tests and for callers outside CLI11:
// empty when the text passes.
std::string int_range_error(const std::string& text, int64_t lo, int64_t hi);
std::string real_range_error(const std::string& text, double lo, double hi);

// size rounded up to a multiple of stride (size >= 1, stride >= 1).
int64_t round_up_to_stride(int64_t size, int64_t stride);

}  // namespace auxft::apps
