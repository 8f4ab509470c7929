// One helper for the tests that assert an error's text: the what() of the
// exception of type E (any std::exception by default) that f throws, or ""
// when f returns normally, so a missing error fails the test's comparison.
// An exception of another type propagates and fails the test too.
#pragma once

#include <exception>
#include <string>
#include <utility>

namespace auxft::testing {

template <typename E = std::exception, typename F>
std::string error_message(F&& f) {
  try {
    std::forward<F>(f)();
  } catch (const E& e) {
    return e.what();
  }
  return "";
}

}  // namespace auxft::testing
