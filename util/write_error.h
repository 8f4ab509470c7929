// One wording for a failed write, used by every writer (util/atomic_file.cpp,
// the oracle cache's own fd writers): "<errno text> writing <path>", e.g.
// "no space left on device writing runs/x/weights/last.safetensors" or
// "read-only file system writing out/m.onnx". The path is the file the user
// asked for (not its temp file), so the message says what was not written.
#pragma once

#include <filesystem>
#include <string>

namespace auxft::util {

// `err` is an errno value (ENOSPC, EROFS, EACCES, EDQUOT, ...).
std::string write_error_message(const std::filesystem::path& path, int err);

}  // namespace auxft::util
