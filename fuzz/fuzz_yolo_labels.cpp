// Fuzz target: YOLO label lines (data/labels.h): the whole input as a label
// file (strict, then lenient with a class count), and each line through
// parse_label_line. Accepted boxes must be finite, normalised and in class range.
#include <cmath>
#include <sstream>

#include "data/labels.h"
#include "fuzz/fuzz_support.h"

namespace {

void check_box(const auxft::data::Box& b, int num_classes) {
  const float v[4] = {b.cx, b.cy, b.w, b.h};
  for (float x : v)
    if (!std::isfinite(x) || x < 0.f || x > 1.f) throw std::logic_error("labels: accepted a coordinate outside [0, 1]");
  if (b.cls < 0 || (num_classes > 0 && b.cls >= num_classes)) throw std::logic_error("labels: accepted a bad class id");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace auxft;
  const std::string_view bytes = fuzz::as_view(data, size);
  const std::string path = fuzz::write_scratch("input.txt", bytes);
  for (bool lenient : {false, true}) {
    data::LabelOptions opt;
    opt.lenient = lenient;
    opt.num_classes = lenient ? 31 : -1;
    opt.max_warnings = 0;  // keep the fuzzer's output quiet
    data::LabelStats stats;
    fuzz::accepts([&] {
      for (const data::Box& b : data::read_label_file(path, opt, stats)) check_box(b, opt.num_classes);
    });
  }
  std::istringstream lines{std::string(bytes)};
  for (std::string line; std::getline(lines, line);) {
    data::Box b;
    fuzz::accepts([&] {
      if (data::parse_label_line(line, 80, b)) check_box(b, 80);
    });
  }
  return 0;
}
