// Checking a shard file on disk against the plan: what of it a rerun keeps
// (oracle/oracle_cache_writer_steps.h).
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "oracle/oracle_cache_ranks.h"
#include "oracle/oracle_cache_writer_steps.h"

namespace auxft::oracle::cache_writer {

using namespace cache_format;

// Reads exactly len bytes at off; false on a short read or an error.
bool pread_all(int fd, void* data, uint64_t len, uint64_t off) {
  auto* c = static_cast<char*>(data);
  while (len > 0) {
    const ssize_t r = ::pread(fd, c, len, static_cast<off_t>(off));
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) return false;
    c += r, off += static_cast<uint64_t>(r), len -= static_cast<uint64_t>(r);
  }
  return true;
}

// Checks shard k against the plan and verifies every entry's checksum (a
// full read of the file: what a rerun costs). Throws CacheError when the
// path is something other than a regular file.
ShardCheck check_shard(const Plan& p, int64_t k, const std::vector<CacheImage>& images,
                       const std::map<std::string, std::string>& old_errors) {
  ShardCheck c;
  const std::string path = p.dir + "/" + shard_name(k);
  std::error_code ec;
  if (!fs::exists(path, ec)) return c;
  FdCloser f{open_regular_file(path)};
  struct stat st;
  if (::fstat(f.fd, &st) != 0) return c;
  const uint64_t file_size = static_cast<uint64_t>(st.st_size);
  const int64_t n = p.shard_count(k, static_cast<int64_t>(images.size()));
  std::string head(data_offset_for(static_cast<uint64_t>(n)), '\0');
  if (!pread_all(f.fd, head.data(), head.size(), 0)) return c;
  ShardHeader& h = c.header;
  if (!decode_header(reinterpret_cast<const uint8_t*>(head.data()), head.size(), file_size, h).empty()) return c;
  if (std::memcmp(h.fingerprint, p.fp, 8) != 0 || h.first != static_cast<uint64_t>(k * p.shard_size) ||
      h.count != static_cast<uint64_t>(n) || h.C != p.C || h.h != p.gh || h.w != p.gw ||
      file_size != h.data_offset + h.entry_bytes * h.count)
    return c;
  for (int64_t j = 0; j < n; ++j)
    if (h.records[j].stamp != stamp_of(images[static_cast<size_t>(k * p.shard_size + j)])) return c;
  c.usable = true;
  c.keep.assign(static_cast<size_t>(n), false);
  std::string entry(h.entry_bytes, '\0');
  for (int64_t j = 0; j < n; ++j) {
    const CacheImage& im = images[static_cast<size_t>(k * p.shard_size + j)];
    const bool intact = pread_all(f.fd, entry.data(), h.entry_bytes, h.data_offset + h.entry_bytes * j) &&
                        fnv1a64(entry.data(), h.entry_bytes) == h.records[j].checksum;
    if (!intact) {
      ++c.corrupt;
      std::fprintf(stderr, "%swarning: %s entry %lld (key '%s'): checksum mismatch, recomputing it\n",
                   cache_ranks::rank_prefix(dist::world()).c_str(), path.c_str(), static_cast<long long>(j),
                   im.key.c_str());
    }
    // A failed entry's reason lives in the manifest; without it, redo the entry.
    c.keep[static_cast<size_t>(j)] = intact && (h.records[j].status == 0 || old_errors.count(im.key));
  }
  return c;
}

}  // namespace auxft::oracle::cache_writer
