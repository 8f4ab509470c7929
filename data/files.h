// File-system helpers shared by the dataset readers and writers: the
// DataError convention, link-or-copy of images (temp name + rename, so a
// killed run never leaves half a file), image listing and the YOLO images ->
// labels path substitution. Atomic writes of bytes are util/atomic_file.h.
#pragma once

#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

namespace auxft::data {

namespace fs = std::filesystem;

// Every data-format error (a bad label line, a malformed CSV row, a missing
// yaml key) is a DataError whose message starts with "file:line: " where a
// line is known, "file: " otherwise.
struct DataError : std::runtime_error {
  using std::runtime_error::runtime_error;
};
[[noreturn]] void data_error(const std::string& file, int64_t line, const std::string& msg);
std::string where(const std::string& file, int64_t line);  // "file:line" or "file"

// Reads a whole (small) file; throws DataError naming the file if it cannot,
// or when it holds more than max_bytes (issue 15: a list file, manifest or
// JSON table is read whole, so "/dev/zero" or a 50 GB file given as one must
// be refused, not exhaust the memory):
//   "list.txt: file of 70000000 bytes exceeds the limit of 67108864 bytes (64 MiB) for a text file"
inline constexpr uint64_t kMaxTextFileBytes = uint64_t{64} << 20;
std::string read_text_file(const fs::path& path, uint64_t max_bytes = kMaxTextFileBytes);

// How an image gets into an output dataset.
enum class PlaceMode { kAuto, kHardlink, kSymlink, kCopy };  // kAuto: hardlink, else copy
enum class Placed { kExisting, kLinked, kCopied };
PlaceMode parse_place_mode(const std::string& s);  // "auto" | "hardlink" | "symlink" | "copy"

// Puts src at dst unless dst already exists with the same size. The new entry
// appears atomically (made under a temp name, then renamed).
Placed place_file(const fs::path& src, const fs::path& dst, PlaceMode mode);

// File-name extensions ultralytics accepts as images (lower case, no dot).
bool is_image_file(const fs::path& p);
// All image files under dir (recursive), sorted by path.
std::vector<fs::path> list_images(const fs::path& dir);

// The label file of an image: the last "/images/" path component becomes
// "/labels/" and the extension ".txt" (ultralytics img2label_paths). An image
// outside any images/ folder gets the .txt next to it.
fs::path label_path_for(const fs::path& image);

}  // namespace auxft::data
