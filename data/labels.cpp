#include "data/labels.h"

#include <algorithm>
#include <bit>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <system_error>
#include <unordered_set>

#include "data/files.h"
#include "util/printable.h"

namespace auxft::data {

void LabelStats::merge(const LabelStats& o) {
  files += o.files;
  missing += o.missing;
  empty += o.empty;
  boxes += o.boxes;
  bad_lines += o.bad_lines;
  duplicates += o.duplicates;
  warnings_printed += o.warnings_printed;
}

namespace {

std::vector<std::string> split_ws(const std::string& line) {
  std::vector<std::string> tok;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    const size_t b = i;
    while (i < line.size() && !std::isspace(static_cast<unsigned char>(line[i]))) ++i;
    if (i > b) tok.push_back(line.substr(b, i - b));
  }
  return tok;
}

double parse_number(const std::string& t, const char* what) {
  double v = 0;
  const auto res = std::from_chars(t.data(), t.data() + t.size(), v);
  if (res.ec != std::errc() || res.ptr != t.data() + t.size() || !std::isfinite(v))
    throw DataError(std::string("bad ") + what + " '" + util::printable(t) + "' (not a number)");
  return v;
}

// [0, 1] with a little slack for values printed with rounding.
double check_unit(double v, const char* what) {
  constexpr double kSlack = 1e-6;
  if (v < -kSlack || v > 1.0 + kSlack) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "%s %.6g is outside [0, 1] (labels must be normalised)", what, v);
    throw DataError(buf);
  }
  return std::clamp(v, 0.0, 1.0);
}

// std::getline that stops one byte past `max_bytes`: the caller sees a line
// longer than the limit and refuses it, without reading a newline-free
// multi-GB file into one string.
bool read_bounded_line(std::istream& in, std::string& line, int64_t max_bytes) {
  line.clear();
  std::streambuf* sb = in.rdbuf();
  bool any = false;
  for (;;) {
    const int c = sb->sbumpc();
    if (c == std::char_traits<char>::eof()) break;
    any = true;
    if (c == '\n') break;
    line.push_back(static_cast<char>(c));
    if (static_cast<int64_t>(line.size()) > max_bytes) break;
  }
  return any;
}

}  // namespace

bool parse_label_line(const std::string& line, int num_classes, Box& out) {
  const auto tok = split_ws(line);
  if (tok.empty()) return false;
  if (tok.size() < 5)
    throw DataError("expected 'class cx cy w h', got " + std::to_string(tok.size()) + " value(s)");
  const double c = parse_number(tok[0], "class id");
  if (c < 0 || c != std::floor(c)) throw DataError("bad class id '" + util::printable(tok[0]) + "' (must be an integer >= 0)");
  if (c > kMaxClassId)
    throw DataError("class id " + tok[0] + " > " + std::to_string(kMaxClassId) + " (limit on class ids)");
  if (num_classes > 0 && c >= num_classes)
    throw DataError("class id " + tok[0] + " >= number of classes " + std::to_string(num_classes));
  out.cls = static_cast<int>(c);
  if (tok.size() == 5) {
    const double cx = check_unit(parse_number(tok[1], "cx"), "cx");
    const double cy = check_unit(parse_number(tok[2], "cy"), "cy");
    const double w = check_unit(parse_number(tok[3], "w"), "w");
    const double h = check_unit(parse_number(tok[4], "h"), "h");
    out.cx = static_cast<float>(cx);
    out.cy = static_cast<float>(cy);
    out.w = static_cast<float>(w);
    out.h = static_cast<float>(h);
    return true;
  }
  // Polygon: an even number (>= 6) of coordinates after the class.
  if ((tok.size() - 1) % 2 != 0 || tok.size() < 7)
    throw DataError("expected 5 values (box) or class + >= 3 x,y pairs (polygon), got " +
                    std::to_string(tok.size()) + " values");
  double x0 = 1, y0 = 1, x1 = 0, y1 = 0;
  for (size_t i = 1; i < tok.size(); i += 2) {
    const double x = check_unit(parse_number(tok[i], "x"), "x");
    const double y = check_unit(parse_number(tok[i + 1], "y"), "y");
    x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
  }
  out.cx = static_cast<float>((x0 + x1) / 2);
  out.cy = static_cast<float>((y0 + y1) / 2);
  out.w = static_cast<float>(x1 - x0);
  out.h = static_cast<float>(y1 - y0);
  return true;
}

namespace {
// A hash consistent with Box::operator== (float ==): -0 and +0 hash alike;
// a NaN never equals itself, so it never counts as a duplicate either way.
struct BoxHash {
  size_t operator()(const Box& b) const {
    size_t h = std::hash<int>()(b.cls);
    for (float v : {b.cx, b.cy, b.w, b.h})
      h = h * 1000003u ^ std::hash<uint32_t>()(std::bit_cast<uint32_t>(v == 0.0f ? 0.0f : v));
    return h;
  }
};
}  // namespace

std::vector<Box> read_label_file(const std::string& path, const LabelOptions& opt, LabelStats& stats) {
  std::vector<Box> boxes;
  std::unordered_set<Box, BoxHash> seen;  // duplicates in O(1) each (up to max_rows rows)
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    std::error_code ec;
    if (std::filesystem::exists(path, ec)) data_error(path, 0, "label file exists but cannot be read");
    ++stats.missing;
    return boxes;
  }
  ++stats.files;
  std::string line;
  int64_t line_no = 0, rows = 0;
  while (read_bounded_line(in, line, opt.max_line_bytes)) {
    ++line_no;
    if (static_cast<int64_t>(line.size()) > opt.max_line_bytes)
      data_error(path, line_no, "line longer than " + std::to_string(opt.max_line_bytes) + " bytes (limit max_line_bytes)");
    if (!line.empty() && line.back() == '\r') line.pop_back();
    Box b;
    bool parsed = false;
    try {
      parsed = parse_label_line(line, opt.num_classes, b);
      if (!parsed) continue;  // blank
    } catch (const DataError& e) {
      if (!opt.lenient) data_error(path, line_no, e.what());
      ++stats.bad_lines;
      if (stats.warnings_printed < opt.max_warnings) {
        std::fprintf(stderr, "warning: %s: %s (line skipped)\n", util::printable(where(path, line_no)).c_str(),
                     e.what());
        ++stats.warnings_printed;
      }
    }
    // Malformed rows count too: a lenient read must not crawl through millions of them.
    if (++rows > opt.max_rows)
      data_error(path, line_no, "more than " + std::to_string(opt.max_rows) + " rows (limit max_rows)");
    if (!parsed) continue;
    if (!seen.insert(b).second) {
      ++stats.duplicates;
      continue;
    }
    boxes.push_back(b);
  }
  if (in.bad()) data_error(path, line_no, "read error");
  if (boxes.empty()) ++stats.empty;
  stats.boxes += static_cast<int64_t>(boxes.size());
  return boxes;
}

namespace {
// Shortest round-trip form for the value's own type (a float label value
// prints as "0.1", not as the double 0.10000000149011612).
template <typename T>
void append_shortest(std::string& s, T v) {
  char buf[32];
  const auto res = std::to_chars(buf, buf + sizeof buf, v);
  s.append(buf, res.ptr);
  // Python's str(float) always shows a decimal point or exponent ("1.0", "0.0").
  const std::string_view t(buf, static_cast<size_t>(res.ptr - buf));
  if (t.find_first_of(".e") == std::string_view::npos && t.find("inf") == std::string_view::npos &&
      t.find("nan") == std::string_view::npos)
    s += ".0";
}
}  // namespace

std::string format_label_line(int cls, double cx, double cy, double w, double h) {
  std::string s = std::to_string(cls);
  for (double v : {cx, cy, w, h}) {
    s += ' ';
    append_shortest(s, v);
  }
  s += '\n';
  return s;
}

std::string format_labels(const std::vector<Box>& boxes) {
  std::string s;
  for (const Box& b : boxes) {
    s += std::to_string(b.cls);
    for (float v : {b.cx, b.cy, b.w, b.h}) {
      s += ' ';
      append_shortest(s, v);
    }
    s += '\n';
  }
  return s;
}

}  // namespace auxft::data
