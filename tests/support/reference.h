// Reference values from the Python scripts under tests/**/ref/ (Debian's
// python3 with python3-torch / python3-numpy; never needed by the library).
//
// reference_dir(script, args) runs `AUXFT_PYTHON <repo>/<script> <dir> <args>`
// once and returns <dir>. ctest runs every TEST in its own process and a
// torch import costs seconds, so the outputs are cached across processes in
// the build tree, keyed by a hash of the script's contents and the args; a
// run writes into a private folder renamed into place, so parallel tests
// never see a half-written cache. A failing script throws with its command.
#pragma once

#include <string>

namespace auxft::testing {

std::string reference_dir(const std::string& script_relative_path, const std::string& args = "");

}  // namespace auxft::testing
