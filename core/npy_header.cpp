// A strict reader of the .npy header dict (see npy_header.h).
#include "core/npy_header.h"

#include <cctype>
#include <limits>
#include <stdexcept>

#include "util/parse.h"

namespace auxft {
namespace {

[[noreturn]] void bad(const std::string& why) { throw std::invalid_argument("header: " + why); }

class DictReader {
 public:
  explicit DictReader(std::string_view s) : s_(s) {}

  NpyHeader read() {
    NpyHeader h;
    bool seen_descr = false, seen_order = false, seen_shape = false;
    expect('{', "the header is not a dict (no '{')");
    for (skip_space(); !at('}');) {
      const std::string key = quoted("a key");
      expect(':', "no ':' after '" + key + "'");
      if (key == "descr") once(seen_descr, key), h.descr = descr();
      else if (key == "fortran_order") once(seen_order, key), h.fortran_order = boolean();
      else if (key == "shape") once(seen_shape, key), h.shape = shape();
      else bad("unexpected key '" + key + "' (the keys are descr, fortran_order and shape)");
      skip_space();
      if (!at('}')) expect(',', "no ',' or '}' after the value of '" + key + "'");
      skip_space();
    }
    ++i_;  // the '}'
    skip_space();
    if (i_ != s_.size()) bad("text after the dict's '}'");
    if (!seen_descr || !seen_order || !seen_shape)
      bad(std::string("missing key '") + (!seen_descr ? "descr" : !seen_order ? "fortran_order" : "shape") + "'");
    return h;
  }

 private:
  void skip_space() {
    while (i_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[i_]))) ++i_;
  }
  bool at(char c) const { return i_ < s_.size() && s_[i_] == c; }
  void expect(char c, const std::string& why) {
    skip_space();
    if (!at(c)) bad(why);
    ++i_;
    skip_space();
  }
  static void once(bool& seen, const std::string& key) {
    if (seen) bad("the key '" + key + "' appears twice");
    seen = true;
  }
  // A '...' or "..." string without escapes (numpy writes none in these values).
  std::string quoted(const std::string& what) {
    skip_space();
    if (!at('\'') && !at('"')) bad("expected " + what + " in quotes");
    const char q = s_[i_++];
    const size_t end = s_.find(q, i_);
    if (end == std::string_view::npos) bad("unterminated string");
    const std::string text(s_.substr(i_, end - i_));
    if (text.find('\\') != std::string::npos) bad("escapes in '" + text + "' are not supported");
    i_ = end + 1;
    return text;
  }
  std::string descr() {
    if (at('[')) bad("a structured dtype (a list descr) is not supported");
    return quoted("the descr");
  }
  bool boolean() {
    for (const auto& [word, value] : {std::pair{std::string_view("True"), true}, {std::string_view("False"), false}})
      if (s_.substr(i_, word.size()) == word && !word_goes_on(i_ + word.size())) {
        i_ += word.size();
        return value;
      }
    bad("fortran_order must be True or False");
  }
  bool word_goes_on(size_t j) const {
    return j < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[j])) || s_[j] == '_');
  }
  std::vector<int64_t> shape() {
    const size_t start = i_;
    if (!at('(')) bad("the shape is not a tuple");
    const size_t close = s_.find(')', i_);
    if (close == std::string_view::npos) bad("the shape's tuple is not closed");
    const std::string text(s_.substr(start, close + 1 - start));
    ++i_;
    std::vector<int64_t> dims;
    bool trailing_comma = false;
    for (skip_space(); !at(')'); skip_space()) {
      dims.push_back(dimension(text));
      skip_space();
      trailing_comma = at(',');
      if (trailing_comma) ++i_;
      else if (!at(')')) bad("shape " + text + ": expected ',' or ')' after a dimension");
    }
    ++i_;  // the ')'
    if (dims.size() == 1 && !trailing_comma) bad("shape " + text + " is an int, not a tuple (write (n,))");
    if (dims.size() > kMaxNpyDims)
      bad("shape " + text + " has " + std::to_string(dims.size()) + " dimensions, at most " +
          std::to_string(kMaxNpyDims));
    check_element_count(dims, text);
    return dims;
  }
  int64_t dimension(const std::string& text) {
    const size_t begin = i_;
    while (i_ < s_.size() && std::isdigit(static_cast<unsigned char>(s_[i_]))) ++i_;
    if (i_ == begin) bad("shape " + text + ": a dimension must be a non-negative integer");
    const std::string_view digits = s_.substr(begin, i_ - begin);
    if (at('L')) ++i_;  // Python 2's long suffix, as numpy's _filter_header drops it
    if (word_goes_on(i_) || at('.')) bad("shape " + text + ": a dimension must be a non-negative integer");
    try {
      return util::parse_int64(digits, "shape dimension");
    } catch (const std::out_of_range& e) {  // "shape dimension: '...' is out of the 64-bit integer range"
      throw std::invalid_argument(e.what());
    }
  }
  // Strides and numel are products of the dimensions (a 0 among them does
  // not keep the others from overflowing a stride).
  static void check_element_count(const std::vector<int64_t>& dims, const std::string& text) {
    int64_t product = 1;
    for (int64_t d : dims)
      if (d != 0 && __builtin_mul_overflow(product, d, &product))
        bad("shape " + text + ": the element count overflows 64 bits");
  }

  std::string_view s_;
  size_t i_ = 0;
};

}  // namespace

NpyHeader parse_npy_header(std::string_view dict) { return DictReader(dict).read(); }

}  // namespace auxft
