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
#include <span>
#include <string>
#include <string_view>

namespace auxft::util {

// "<path>.tmp.<pid>": unique per process, recognisable by remove_stale_temp_files.
std::filesystem::path temp_path_for(const std::filesystem::path& path);

// What a commit survives. rename(2) alone is atomic under a kill; after a power
// loss the rename may be lost or, worse, the new name may point at a file whose
// data never reached the disk (ext4 delayed allocation). `durable` fsyncs the
// temp file before the rename and the folder after it (~6 ms a file on ext4):
// checkpoints, the prototype store, results.csv, args.yaml, exports.
// `rename_only` skips both, for outputs a rerun regenerates in bulk (dataset
// builders' files via write_file_if_changed, detect's labels and images,
// placed images). docs/reliability.md "Atomic writes and durability".
enum class Sync { durable, rename_only };

// Renames `tmp` over `path`; on failure removes `tmp` and throws
// std::runtime_error naming both. The fault hook above fires here.
void commit_file(const std::filesystem::path& tmp, const std::filesystem::path& path, Sync sync = Sync::durable);

// Test hook: called with "fsync-file" (the temp file), "rename" (the target) and
// "fsync-dir" (its folder) as commit_file does each; null (the default) = off.
using SyncTrace = void (*)(const char* step, const std::filesystem::path& path);
void set_sync_trace(SyncTrace trace);

// Writes `bytes` to `path` atomically (steps 1-3), creating the parent folders.
// Throws std::runtime_error naming the file when it cannot create, write
// (disk full) or rename; nothing is left behind then.
void write_file_atomic(const std::filesystem::path& path, std::string_view bytes);

// write_file_atomic of the concatenation of `parts`, without building it in memory
// (a checkpoint's header and tensors). Errors read "<errno text> writing <path>"
// (util/write_error.h), from create, write or close; the temp file is removed.
void write_file_atomic_parts(const std::filesystem::path& path, std::span<const std::string_view> parts,
                             Sync sync = Sync::durable);

// write_file_atomic unless `path` already holds exactly `bytes`: then it writes
// nothing (the file and its mtime stay) and returns false, so a re-run of a
// dataset builder is a no-op. Returns true when it wrote. Throws as above.
// Sync::rename_only: its callers write regenerable outputs, many small files.
bool write_file_if_changed(const std::filesystem::path& path, std::string_view bytes);

// Removes the temp files (parse_temp_name) in `dir` (not recursive) whose writer
// is gone: no live process has that pid (a live one, this process included,
// keeps its file). Returns how many were removed; a missing dir gives 0.
int remove_stale_temp_files(const std::filesystem::path& dir);

// remove_stale_temp_files for one file's temps only ("<path>.tmp.<pid>..."):
// for commands that replace one file per run (the prototype store, an
// export), so a run cleans up after a killed predecessor without touching
// other files' temps in a folder it does not own.
int remove_stale_temp_files_of(const std::filesystem::path& path);

// True for a temp name "<anything>.tmp.<pid>" or "<anything>.tmp.<pid>.<n>" (the
// form older dataset writers left); sets *pid when pid is not null.
bool parse_temp_name(const std::string& filename, int64_t* pid);

}  // namespace auxft::util
