// A small text progress bar with rate and ETA, for long loops (the OpenImages
// import, the synthetic generator, oracle caching, training epochs).
//
//   Progress bar("train", total_bytes, "B");
//   while (...) bar.update(bytes_read);   // absolute position
//   bar.finish();
//
// On a terminal the bar redraws one line in place (at most ~8 times a
// second); when stderr is a file or a pipe (CI logs) it prints a full line
// every `log_every_s` seconds instead, so logs stay short. The format follows
// tqdm, which users of the Python tools know:
//   train:  42% |########            | 1.2G/2.9G [00:31<00:43, 38.9MB/s]
// With total == 0 (unknown) it shows the count and the rate only.
#pragma once

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>

namespace auxft {

class Progress {
 public:
  // unit: "" for plain items ("it"), "B" for bytes (scaled with K/M/G).
  Progress(std::string label, int64_t total, std::string unit = "", std::FILE* out = stderr);
  ~Progress();  // finishes the bar if finish() was not called
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void update(int64_t position);           // absolute position
  void advance(int64_t n = 1) { update(position_ + n); }
  void set_total(int64_t total) { total_ = total; }
  void set_postfix(std::string text) { postfix_ = std::move(text); }  // e.g. "loss 1.23"
  // Draws the final state and ends the line.
  void finish();

  int64_t position() const { return position_; }
  double elapsed_s() const;
  // Items (or bytes) per second so far; 0 before any progress.
  double rate() const;
  // Seconds left at the current rate; negative when unknown.
  double eta_s() const;
  // The line as it would be drawn now (without the carriage return).
  std::string render() const;

  // Formatting helpers, public for reuse and tests.
  static std::string format_duration(double seconds);  // "01:02" or "1:02:03"
  static std::string format_amount(double value, const std::string& unit);  // "1.2G" / "1234"

  double log_every_s = 10.0;  // non-terminal output: seconds between lines

 private:
  void draw(bool final_line);

  std::string label_, unit_, postfix_;
  int64_t total_ = 0, position_ = 0;
  std::FILE* out_;
  bool tty_ = false, finished_ = false;
  std::chrono::steady_clock::time_point start_, last_draw_;
};

}  // namespace auxft
