// The header dict of a .npy file, parsed as strictly as numpy.lib.format
// reads it (issue 15, hostile input): a Python dict literal with exactly the
// keys 'descr' (a string), 'fortran_order' (True/False) and 'shape' (a tuple
// of non-negative ints: "()", "(3,)", "(2, 3)"), in any order, each once.
// Refused, where the former regex reader took them: a missing brace, extra or
// repeated keys, "(2.5,)" or "(2, -3)" (read as 2x5 and 2x3), "(3)" (an int,
// not a tuple), more than kMaxNpyDims dimensions, a shape whose element count
// overflows int64. numpy's own Python 2 'L' suffix ("(3L,)") is accepted.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace auxft {

inline constexpr size_t kMaxNpyDims = 64;  // numpy 2's NPY_MAXDIMS

struct NpyHeader {
  std::string descr;  // "<f4", "|u1", ...; a structured (list) descr is refused
  bool fortran_order = false;
  std::vector<int64_t> shape;
};

// Throws std::invalid_argument with the reason ("header: shape (2, -3): ...").
NpyHeader parse_npy_header(std::string_view dict);

}  // namespace auxft
