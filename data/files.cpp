#include "data/files.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <fstream>
#include <set>
#include <stdexcept>
#include <utility>
#include <sstream>
#include <system_error>

#include "util/atomic_file.h"
#include "util/write_error.h"

namespace auxft::data {

std::string where(const std::string& file, int64_t line) {
  return line > 0 ? file + ":" + std::to_string(line) : file;
}

void data_error(const std::string& file, int64_t line, const std::string& msg) {
  throw DataError(where(file, line) + ": " + msg);
}

namespace {

[[noreturn]] void text_file_too_large(const fs::path& path, const std::string& size, uint64_t max_bytes) {
  const std::string mib = max_bytes % (1 << 20) == 0 ? " (" + std::to_string(max_bytes >> 20) + " MiB)" : "";
  data_error(path.string(), 0,
             "file of " + size + " bytes exceeds the limit of " + std::to_string(max_bytes) + " bytes" + mib +
                 " for a text file");
}

}  // namespace

std::string read_text_file(const fs::path& path, uint64_t max_bytes) {
  std::ifstream in(path, std::ios::binary);
  if (!in) data_error(path.string(), 0, "cannot open file");
  std::error_code ec;
  const uintmax_t size = fs::file_size(path, ec);  // fails for a pipe or a device: the read below bounds those
  if (!ec && size > max_bytes) text_file_too_large(path, std::to_string(size), max_bytes);
  std::string text;
  char chunk[1 << 16];
  while (in.read(chunk, sizeof chunk) || in.gcount() > 0) {
    text.append(chunk, static_cast<size_t>(in.gcount()));
    if (text.size() > max_bytes) text_file_too_large(path, "more than " + std::to_string(max_bytes), max_bytes);
  }
  if (in.bad()) data_error(path.string(), 0, "read error");
  return text;
}

PlaceMode parse_place_mode(const std::string& s) {
  if (s == "auto") return PlaceMode::kAuto;
  if (s == "hardlink") return PlaceMode::kHardlink;
  if (s == "symlink") return PlaceMode::kSymlink;
  if (s == "copy") return PlaceMode::kCopy;
  throw std::invalid_argument("unknown mode '" + s + "' (auto, hardlink, symlink or copy)");
}

namespace {

// src -> tmp by read/write: fs::copy_file turns a short sendfile (a full disk)
// into EIO (libstdc++), so its error read "cannot place ...: Input/output error".
// A failed write throws util/write_error.h's "<errno text> writing <dst>".
void copy_to_temp(const fs::path& src, const fs::path& tmp, const fs::path& dst) {
  const int in = ::open(src.c_str(), O_RDONLY | O_CLOEXEC);
  if (in < 0) data_error(src.string(), 0, std::string("cannot read source: ") + std::strerror(errno));
  const int out = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  int read_err = 0, write_err = out < 0 ? errno : 0;
  char buf[1 << 16];
  while (out >= 0 && read_err == 0 && write_err == 0) {
    const ssize_t n = ::read(in, buf, sizeof buf);
    if (n <= 0) {
      read_err = n < 0 && errno != EINTR ? errno : 0;
      if (n == 0 || read_err != 0) break;
      continue;
    }
    for (ssize_t done = 0; done < n && write_err == 0;) {
      const ssize_t w = ::write(out, buf + done, static_cast<size_t>(n - done));
      if (w >= 0) done += w;
      else if (errno != EINTR) write_err = errno;
    }
  }
  ::close(in);
  if (out >= 0 && ::close(out) != 0 && write_err == 0) write_err = errno;
  if (read_err == 0 && write_err == 0) return;
  std::error_code ignore;
  fs::remove(tmp, ignore);
  if (read_err != 0) data_error(src.string(), 0, std::string("cannot read source: ") + std::strerror(read_err));
  throw std::runtime_error(util::write_error_message(dst, write_err));
}

}  // namespace

Placed place_file(const fs::path& src, const fs::path& dst, PlaceMode mode) {
  std::error_code ec;
  const auto src_size = fs::file_size(src, ec);
  if (ec) data_error(src.string(), 0, "cannot read source: " + ec.message());
  // An existing entry of the right size is taken as done: the temp+rename
  // protocol below means no half-written file can be sitting at dst.
  const auto dst_size = fs::file_size(dst, ec);
  if (!ec && dst_size == src_size) return Placed::kExisting;

  fs::create_directories(dst.parent_path());
  const fs::path tmp = util::temp_path_for(dst);
  Placed how = Placed::kLinked;
  ec.clear();
  if (mode == PlaceMode::kSymlink) {
    fs::create_symlink(fs::absolute(src), tmp, ec);
  } else if (mode != PlaceMode::kCopy) {
    fs::create_hard_link(src, tmp, ec);
  }
  if (mode == PlaceMode::kCopy || (mode == PlaceMode::kAuto && ec)) {
    // Hard links fail across file systems (EXDEV) or where not allowed: copy.
    ec.clear();
    copy_to_temp(src, tmp, dst);
    how = Placed::kCopied;
  }
  if (ec) {
    std::error_code ignore;
    fs::remove(tmp, ignore);
    data_error(dst.string(), 0, "cannot place " + src.string() + ": " + ec.message());
  }
  try {
    util::commit_file(tmp, dst, util::Sync::rename_only);  // a copy of a source: regenerable
  } catch (const std::exception& e) {
    data_error(dst.string(), 0, e.what());
  }
  return how;
}

bool is_image_file(const fs::path& p) {
  std::string ext = p.extension().string();
  if (ext.empty()) return false;
  ext = ext.substr(1);
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  static const char* kExts[] = {"bmp", "dng", "jpeg", "jpg", "mpo", "png", "tif", "tiff", "webp", "pfm"};
  for (const char* e : kExts)
    if (ext == e) return true;
  return false;
}

std::vector<fs::path> list_images(const fs::path& dir) {
  std::vector<fs::path> out;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) data_error(dir.string(), 0, "not a directory");
  // Symlinked folders are followed (datasets are often assembled from links),
  // each real folder once: a link back up the tree (a -> .) would otherwise
  // recurse until the path is too long.
  std::set<std::pair<dev_t, ino_t>> visited;
  auto first_visit = [&](const fs::path& d) {
    struct stat st {};
    if (::stat(d.c_str(), &st) != 0) return false;
    return visited.emplace(st.st_dev, st.st_ino).second;
  };
  first_visit(dir);
  for (auto it = fs::recursive_directory_iterator(dir, fs::directory_options::follow_directory_symlink);
       it != fs::recursive_directory_iterator(); ++it) {
    const auto name = it->path().filename().string();
    if (!name.empty() && name[0] == '.') {  // temp files of an interrupted writer, .DS_Store, ...
      if (it->is_directory()) it.disable_recursion_pending();
      continue;
    }
    if (it->is_directory(ec) && !first_visit(it->path())) {
      it.disable_recursion_pending();
      continue;
    }
    if (it->is_regular_file() && is_image_file(it->path())) out.push_back(it->path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

fs::path label_path_for(const fs::path& image) {
  const std::string s = image.string();
  const std::string sa = "/images/", sb = "/labels/";
  std::string l = s;
  const auto pos = s.rfind(sa);
  if (pos != std::string::npos)
    l = s.substr(0, pos) + sb + s.substr(pos + sa.size());
  else if (s.rfind("images/", 0) == 0)  // a relative path starting in images/
    l = std::string("labels/").append(s, 7);
  return fs::path(l).replace_extension(".txt");
}

}  // namespace auxft::data
