// Atomic file writes: every writer of the project puts a file in place the
// same way, so a kill at any instant leaves either the old or the new file,
// never a torn one:
//   1. write the bytes to a temp file "<path>.tmp.<pid>" in the same folder,
//   2. check the stream (a full disk is an error naming the file),
//   3. commit_file(): rename(2) the temp file over <path> (atomic on POSIX).
//
// Fault injection for the kill tests: with AUXFT_FAULT_KILL_AT_RENAME=N in the
// environment, the process SIGKILLs itself just before its Nth commit_file()
// rename (counted from 1 over the process's life), the same point
// `strace -e inject=rename:signal=SIGKILL:when=N` hits. Unset, it costs one
// branch per commit.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>

namespace auxft::util {

// "<path>.tmp.<pid>": unique per process, recognisable by remove_stale_temp_files.
std::filesystem::path temp_path_for(const std::filesystem::path& path);

// Renames `tmp` over `path`; on failure removes `tmp` and throws
// std::runtime_error naming both. The fault hook above fires here.
void commit_file(const std::filesystem::path& tmp, const std::filesystem::path& path);

// Writes `bytes` to `path` atomically (steps 1-3), creating the parent folders.
// Throws std::runtime_error naming the file when it cannot create, write
// (disk full) or rename; nothing is left behind then.
void write_file_atomic(const std::filesystem::path& path, std::string_view bytes);

// write_file_atomic unless `path` already holds exactly `bytes`: then it writes
// nothing (the file and its mtime stay) and returns false, so a re-run of a
// dataset builder is a no-op. Returns true when it wrote. Throws as above.
bool write_file_if_changed(const std::filesystem::path& path, std::string_view bytes);

// Removes the temp files (parse_temp_name) in `dir` (not recursive) whose writer
// is gone: no live process has that pid (a live one, this process included,
// keeps its file). Returns how many were removed; a missing dir gives 0.
int remove_stale_temp_files(const std::filesystem::path& dir);

// True for a temp name "<anything>.tmp.<pid>" or "<anything>.tmp.<pid>.<n>" (the
// form older dataset writers left); sets *pid when pid is not null.
bool parse_temp_name(const std::string& filename, int64_t* pid);

}  // namespace auxft::util
