// The ZIP container of torch.save (PyTorch >= 1.6): entries stored (never
// compressed) under one top-level folder, `<archive>/data.pkl` (the pickle),
// `<archive>/data/<key>` (raw little-endian storages), `<archive>/version`
// and, in newer files, `<archive>/byteorder`. The whole file is read into
// memory; entries are found through the central directory (ZIP64 records
// included, as torch's writer uses them beyond 4 GiB).
//
// Every defect (no end-of-central-directory record, offsets or sizes beyond
// the file, a compressed or encrypted entry, a duplicate name) throws
// std::runtime_error("<path>: <what> ..."); nothing is read out of bounds.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace auxft::nn {

class TorchZip {
 public:
  explicit TorchZip(const std::string& path);

  const std::string& path() const { return path_; }
  // The top-level folder every entry lives under ("yolov8n" for yolov8n/data.pkl).
  const std::string& archive_name() const { return archive_; }
  bool has(const std::string& name) const { return entries_.count(name) != 0; }
  // The bytes of an entry (a view into the file held by this object).
  std::string_view entry(const std::string& name) const;
  // entry(archive_name() + "/" + relative).
  std::string_view archive_entry(const std::string& relative) const;

  // True when the first bytes are a ZIP local header ("PK\3\4").
  static bool looks_like_zip(std::string_view head);

 private:
  struct Span {
    uint64_t offset = 0, size = 0;
  };
  void read_central_directory();
  void add_entry(std::string name, uint64_t local_header, uint64_t size, uint16_t method, uint16_t flags);

  std::string path_, archive_;
  std::vector<char> bytes_;
  std::map<std::string, Span> entries_;
};

}  // namespace auxft::nn
