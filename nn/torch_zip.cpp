#include "nn/torch_zip.h"

#include <cstring>
#include <fstream>
#include <stdexcept>

namespace auxft::nn {
namespace {

constexpr uint32_t kLocalHeader = 0x04034b50, kCentralHeader = 0x02014b50, kEndOfDirectory = 0x06054b50;
constexpr uint32_t kZip64Locator = 0x07064b50, kZip64End = 0x06064b50;
constexpr uint16_t kZip64ExtraId = 0x0001;

// Little-endian reads bounded by the buffer; `what` names the record in the error.
class Reader {
 public:
  Reader(const std::vector<char>& b, const std::string& path) : b_(b), path_(path) {}
  uint64_t le(uint64_t at, int n, const char* what) const {
    need(at, static_cast<uint64_t>(n), what);
    uint64_t v = 0;
    for (int i = n - 1; i >= 0; --i) v = (v << 8) | static_cast<unsigned char>(b_[at + static_cast<uint64_t>(i)]);
    return v;
  }
  void need(uint64_t at, uint64_t n, const char* what) const {
    if (at > b_.size() || n > b_.size() - at)
      throw std::runtime_error(path_ + ": truncated or corrupt zip: " + what + " at byte " + std::to_string(at) +
                               " (+" + std::to_string(n) + ") runs past the end of the file (" +
                               std::to_string(b_.size()) + " bytes)");
  }

 private:
  const std::vector<char>& b_;
  const std::string& path_;
};

}  // namespace

bool TorchZip::looks_like_zip(std::string_view head) {
  return head.size() >= 4 && std::memcmp(head.data(), "PK\x03\x04", 4) == 0;
}

TorchZip::TorchZip(const std::string& path) : path_(path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path + ": cannot open");
  f.seekg(0, std::ios::end);
  const std::streamoff n = f.tellg();
  f.seekg(0);
  bytes_.resize(static_cast<size_t>(n));
  if (n > 0 && !f.read(bytes_.data(), n)) throw std::runtime_error(path + ": read failed");
  if (!looks_like_zip(std::string_view(bytes_.data(), bytes_.size())))
    throw std::runtime_error(path + ": not a zip archive (PyTorch >= 1.6 torch.save files are zips; the legacy "
                                    "pre-1.6 format is not read: re-save it with torch.save in a current PyTorch)");
  read_central_directory();
}

void TorchZip::read_central_directory() {
  const Reader r(bytes_, path_);
  const uint64_t size = bytes_.size();
  // The end record is 22 bytes plus a comment of at most 65535 bytes.
  uint64_t eocd = UINT64_MAX;
  for (uint64_t back = 22; back <= size && back <= 22 + 65535; ++back)
    if (r.le(size - back, 4, "end record") == kEndOfDirectory) {
      eocd = size - back;
      break;
    }
  if (eocd == UINT64_MAX) throw std::runtime_error(path_ + ": truncated or corrupt zip: no end-of-central-directory record");
  uint64_t count = r.le(eocd + 10, 2, "end record"), dir_size = r.le(eocd + 12, 4, "end record"),
           dir_offset = r.le(eocd + 16, 4, "end record");
  if ((count == 0xFFFF || dir_size == 0xFFFFFFFF || dir_offset == 0xFFFFFFFF) && eocd >= 20 &&
      r.le(eocd - 20, 4, "zip64 locator") == kZip64Locator) {
    const uint64_t z = r.le(eocd - 20 + 8, 8, "zip64 locator");
    if (r.le(z, 4, "zip64 end record") != kZip64End)
      throw std::runtime_error(path_ + ": corrupt zip: no zip64 end record at byte " + std::to_string(z));
    count = r.le(z + 32, 8, "zip64 end record");
    dir_size = r.le(z + 40, 8, "zip64 end record");
    dir_offset = r.le(z + 48, 8, "zip64 end record");
  }
  r.need(dir_offset, dir_size, "central directory");
  uint64_t at = dir_offset;
  for (uint64_t i = 0; i < count; ++i) {
    if (r.le(at, 4, "central directory entry") != kCentralHeader)
      throw std::runtime_error(path_ + ": corrupt zip: central directory entry " + std::to_string(i) + " at byte " +
                               std::to_string(at) + " has a bad signature");
    const auto flags = static_cast<uint16_t>(r.le(at + 8, 2, "central directory entry"));
    const auto method = static_cast<uint16_t>(r.le(at + 10, 2, "central directory entry"));
    uint64_t packed = r.le(at + 20, 4, "central directory entry"), plain = r.le(at + 24, 4, "central directory entry");
    const uint64_t name_len = r.le(at + 28, 2, "central directory entry"), extra_len = r.le(at + 30, 2, "central directory entry"),
                   comment_len = r.le(at + 32, 2, "central directory entry");
    uint64_t local = r.le(at + 42, 4, "central directory entry");
    r.need(at + 46, name_len + extra_len + comment_len, "central directory entry");
    std::string name(bytes_.data() + at + 46, name_len);
    // ZIP64 extra field: the 64-bit values of the fields that read 0xFFFFFFFF, in this order.
    for (uint64_t e = at + 46 + name_len, end = e + extra_len; e + 4 <= end;) {
      const uint64_t id = r.le(e, 2, "extra field"), len = r.le(e + 2, 2, "extra field");
      if (id == kZip64ExtraId) {
        uint64_t p = e + 4;
        for (uint64_t* v : {&plain, &packed, &local})
          if (*v == 0xFFFFFFFF && p + 8 <= e + 4 + len) *v = r.le(p, 8, "zip64 extra field"), p += 8;
      }
      e += 4 + len;
    }
    if (packed != plain && method == 0)
      throw std::runtime_error(path_ + ": corrupt zip: entry '" + name + "' is stored but its sizes differ");
    add_entry(std::move(name), local, plain, method, flags);
    at += 46 + name_len + extra_len + comment_len;
  }
  for (const auto& [name, span] : entries_) {
    const size_t slash = name.find('/');
    if (slash != std::string::npos && name.substr(slash) == "/data.pkl") archive_ = name.substr(0, slash);
  }
  if (archive_.empty()) throw std::runtime_error(path_ + ": a zip but not a torch.save file: no <archive>/data.pkl entry");
}

void TorchZip::add_entry(std::string name, uint64_t local, uint64_t size, uint16_t method, uint16_t flags) {
  if (flags & 1u) throw std::runtime_error(path_ + ": zip entry '" + name + "' is encrypted");
  if (method != 0)
    throw std::runtime_error(path_ + ": zip entry '" + name + "' is compressed (method " + std::to_string(method) +
                             "); torch.save stores entries uncompressed: was the file re-zipped?");
  const Reader r(bytes_, path_);
  if (r.le(local, 4, "local header") != kLocalHeader)
    throw std::runtime_error(path_ + ": corrupt zip: entry '" + name + "' has no local header at byte " +
                             std::to_string(local));
  const uint64_t data = local + 30 + r.le(local + 26, 2, "local header") + r.le(local + 28, 2, "local header");
  r.need(data, size, ("entry '" + name + "'").c_str());
  if (!entries_.emplace(std::move(name), Span{data, size}).second)
    throw std::runtime_error(path_ + ": corrupt zip: a duplicate entry name");
}

std::string_view TorchZip::entry(const std::string& name) const {
  const auto it = entries_.find(name);
  if (it == entries_.end()) throw std::runtime_error(path_ + ": the archive has no entry '" + name + "'");
  return {bytes_.data() + it->second.offset, static_cast<size_t>(it->second.size)};
}

std::string_view TorchZip::archive_entry(const std::string& relative) const {
  return entry(archive_ + "/" + relative);
}

}  // namespace auxft::nn
