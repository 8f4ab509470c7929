#include "util/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>

namespace auxft {

Progress::Progress(std::string label, int64_t total, std::string unit, std::FILE* out)
    : label_(std::move(label)), unit_(std::move(unit)), total_(total), out_(out) {
  tty_ = out_ != nullptr && isatty(fileno(out_));
  start_ = std::chrono::steady_clock::now();
  last_draw_ = start_;
}

Progress::~Progress() {
  if (!finished_) finish();
}

double Progress::elapsed_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

double Progress::rate() const {
  const double t = elapsed_s();
  return (t > 0.0 && position_ > 0) ? static_cast<double>(position_) / t : 0.0;
}

double Progress::eta_s() const {
  const double r = rate();
  if (total_ <= 0 || r <= 0.0) return -1.0;
  return static_cast<double>(std::max<int64_t>(total_ - position_, 0)) / r;
}

std::string Progress::format_duration(double seconds) {
  if (!(seconds >= 0.0)) return "?";
  const int64_t s = static_cast<int64_t>(std::llround(seconds));
  char buf[32];
  if (s >= 3600)
    std::snprintf(buf, sizeof buf, "%lld:%02lld:%02lld", static_cast<long long>(s / 3600),
                  static_cast<long long>(s / 60 % 60), static_cast<long long>(s % 60));
  else
    std::snprintf(buf, sizeof buf, "%02lld:%02lld", static_cast<long long>(s / 60),
                  static_cast<long long>(s % 60));
  return buf;
}

std::string Progress::format_amount(double value, const std::string& unit) {
  char buf[32];
  if (unit == "B") {
    // Bytes: binary-ish scaling with one decimal, tqdm's unit_scale style.
    const char* suffix[] = {"B", "K", "M", "G", "T"};
    int i = 0;
    while (value >= 1000.0 && i < 4) {
      value /= 1024.0;
      ++i;
    }
    std::snprintf(buf, sizeof buf, i == 0 ? "%.0f%s" : "%.1f%s", value, suffix[i]);
  } else if (value == std::floor(value) && value < 1e15) {
    std::snprintf(buf, sizeof buf, "%lld", static_cast<long long>(value));
  } else {
    std::snprintf(buf, sizeof buf, "%.2f", value);
  }
  return buf;
}

std::string Progress::render() const {
  const std::string per = unit_.empty() ? "it/s" : unit_ + "/s";
  const double r = rate();
  std::string rate_text;
  if (unit_ == "B") {
    rate_text = format_amount(r, unit_) + "/s";
  } else {
    char buf[32];
    std::snprintf(buf, sizeof buf, r >= 100 ? "%.0f%s" : "%.2f%s", r, per.c_str());
    rate_text = buf;
  }
  std::string line = label_ + ": ";
  if (total_ > 0) {
    const double frac = std::clamp(static_cast<double>(position_) / total_, 0.0, 1.0);
    constexpr int kWidth = 20;
    const int filled = static_cast<int>(frac * kWidth);
    char pct[8];
    std::snprintf(pct, sizeof pct, "%3d%%", static_cast<int>(frac * 100.0));
    line += pct;
    line += " |" + std::string(filled, '#') + std::string(kWidth - filled, ' ') + "| ";
    line += format_amount(static_cast<double>(position_), unit_) + "/" +
            format_amount(static_cast<double>(total_), unit_);
    line += " [" + format_duration(elapsed_s()) + "<" + format_duration(eta_s()) + ", " +
            rate_text + "]";
  } else {
    line += format_amount(static_cast<double>(position_), unit_);
    line += " [" + format_duration(elapsed_s()) + ", " + rate_text + "]";
  }
  if (!postfix_.empty()) line += " " + postfix_;
  return line;
}

void Progress::draw(bool final_line) {
  if (out_ == nullptr) return;
  const std::string line = render();
  if (tty_) {
    // \33[K clears what a longer previous line left behind.
    std::fprintf(out_, "\r%s\33[K%s", line.c_str(), final_line ? "\n" : "");
  } else {
    std::fprintf(out_, "%s\n", line.c_str());
  }
  std::fflush(out_);
}

void Progress::update(int64_t position) {
  position_ = position;
  if (finished_) return;
  const auto now = std::chrono::steady_clock::now();
  const double since = std::chrono::duration<double>(now - last_draw_).count();
  if (since < (tty_ ? 0.125 : log_every_s)) return;
  last_draw_ = now;
  draw(false);
}

void Progress::finish() {
  if (finished_) return;
  finished_ = true;
  draw(true);  // the real final position: an aborted loop does not show 100%
}

}  // namespace auxft
