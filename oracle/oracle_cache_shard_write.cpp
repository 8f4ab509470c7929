// Computing one shard of the oracle cache (oracle/oracle_cache_writer_steps.h):
// images loaded one batch ahead on a helper thread, the oracle run on each
// batch, the entries written as float16 into a temp file that is fsynced and
// renamed into place. A failure of the image (undecodable) is recorded as a
// failed entry; a failure of the machine (out of memory, too many open files)
// stops the run and records nothing.
#include <fcntl.h>
#include <unistd.h>

#include <opencv2/core.hpp>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <future>
#include <system_error>

#include "core/float16.h"
#include "oracle/oracle_cache_ranks.h"
#include "oracle/oracle_cache_writer_steps.h"
#include "util/atomic_file.h"
#include "util/write_error.h"

namespace auxft::oracle::cache_writer {

using namespace cache_format;

namespace {

struct Loaded {
  Tensor image;       // (3, S, S) or undefined
  std::string error;  // why not (a fault of the image: recorded as a failed entry)
};
struct LoadedBatch {
  std::vector<Loaded> items;
  std::string stop;  // a fault of the machine (memory, file descriptors): the run stops
};

// Whether a loader exception is about the machine rather than the image, so
// that the image must not be recorded as unreadable.
bool is_transient(const std::exception& e) {
  if (dynamic_cast<const std::bad_alloc*>(&e)) return true;
  if (dynamic_cast<const std::system_error*>(&e)) return true;  // EMFILE, ENOMEM, filesystem and stream errors
  if (const auto* cv_err = dynamic_cast<const cv::Exception*>(&e)) return cv_err->code == cv::Error::StsNoMem;
  return false;
}

std::string describe_transient(const std::exception& e) {
  if (dynamic_cast<const std::bad_alloc*>(&e)) return std::string("out of memory (") + e.what() + ")";
  if (dynamic_cast<const cv::Exception*>(&e)) return std::string("out of memory (OpenCV: ") + e.what() + ")";
  return e.what();
}

// Loads images[idx[from]] .. images[idx[to - 1]].
LoadedBatch load_batch(const CacheImageLoader& load, const std::vector<CacheImage>& images,
                       const std::vector<int64_t>& idx, size_t from, size_t to, int64_t S) {
  LoadedBatch out;
  out.items.resize(to - from);
  for (size_t i = from; i < to; ++i) {
    Loaded& l = out.items[i - from];
    const CacheImage& im = images[static_cast<size_t>(idx[i])];
    try {
      l.image = load(im);
      if (l.image.shape() != Shape{3, S, S} || l.image.dtype() != DType::f32)
        l.error = "loader returned " + shape_str(l.image.shape()) + ", expected [3, " + std::to_string(S) + ", " +
                  std::to_string(S) + "] float32";
    } catch (const std::exception& e) {
      if (is_transient(e)) {
        out.stop = im.path + ": " + describe_transient(e) + " while loading it";
        return out;
      }
      l.error = e.what();
    }
    if (!l.error.empty()) l.image = Tensor();
  }
  return out;
}

// The temp file of a shard being written; removed unless committed.
struct TempShard {
  std::string path;
  int fd = -1;
  bool committed = false;
  ~TempShard() {
    if (fd >= 0) ::close(fd);
    if (!committed) ::unlink(path.c_str());
  }
};

std::string key_list(const std::vector<CacheImage>& images, const std::vector<int64_t>& idx) {
  std::string out;
  for (int64_t i : idx) out += (out.empty() ? "" : ", ") + images[static_cast<size_t>(i)].key;
  return out;
}

}  // namespace

void compute_shard(const Plan& p, int64_t k, const std::vector<CacheImage>& images, Oracle& oracle,
                   const CacheWriteOptions& opt, const CacheImageLoader& load, Progress* bar, CacheWriteReport& rep,
                   std::map<std::string, std::string>& errors, const ShardCheck& old) {
  const int64_t first = k * p.shard_size, n = p.shard_count(k, static_cast<int64_t>(images.size()));
  ShardHeader h;
  h.C = static_cast<uint32_t>(p.C), h.h = static_cast<uint32_t>(p.gh), h.w = static_cast<uint32_t>(p.gw);
  h.count = static_cast<uint32_t>(n);
  h.first = static_cast<uint64_t>(first);
  h.entry_bytes = p.entry_bytes;
  h.data_offset = data_offset_for(h.count);
  std::memcpy(h.fingerprint, p.fp, 8);
  h.records.resize(static_cast<size_t>(n));

  const std::string path = p.dir + "/" + shard_name(k);
  TempShard tmp;
  tmp.path = path + ".tmp." + std::to_string(::getpid());
  tmp.fd = ::open(tmp.path.c_str(), O_CREAT | O_TRUNC | O_WRONLY | O_CLOEXEC, 0644);
  if (tmp.fd < 0) throw CacheError("oracle cache: " + util::write_error_message(path, errno));
  auto pwrite_all = [&](const void* data, uint64_t len, uint64_t off) {
    const auto* c = static_cast<const char*>(data);
    while (len > 0) {
      const ssize_t w = ::pwrite(tmp.fd, c, len, static_cast<off_t>(off));
      if (w < 0 && errno == EINTR) continue;
      if (w <= 0)
        throw CacheError("oracle cache: " + util::write_error_message(path, w == 0 ? ENOSPC : errno));
      c += w, off += static_cast<uint64_t>(w), len -= static_cast<uint64_t>(w);
    }
  };
  if (::ftruncate(tmp.fd, static_cast<off_t>(h.data_offset + h.entry_bytes * h.count)) != 0)
    throw CacheError("oracle cache: " + util::write_error_message(path, errno));

  // The verified entries of the file on disk, copied as they are.
  std::vector<int64_t> todo;  // global indices to compute
  if (old.kept() > 0) {
    FdCloser src{open_regular_file(path)};
    std::string entry(p.entry_bytes, '\0');
    for (int64_t slot = 0; slot < n; ++slot) {
      if (!old.keep[static_cast<size_t>(slot)]) continue;
      const uint64_t off = h.data_offset + p.entry_bytes * static_cast<uint64_t>(slot);
      if (!pread_all(src.fd, entry.data(), p.entry_bytes, off) ||
          fnv1a64(entry.data(), p.entry_bytes) != old.header.records[static_cast<size_t>(slot)].checksum)
        throw CacheError("oracle cache: " + path + " changed while it was being repaired; run cache-oracle again");
      pwrite_all(entry.data(), p.entry_bytes, off);
      h.records[static_cast<size_t>(slot)] = old.header.records[static_cast<size_t>(slot)];
    }
  }
  for (int64_t slot = 0; slot < n; ++slot)
    if (!(old.usable && old.keep[static_cast<size_t>(slot)])) todo.push_back(first + slot);

  const std::vector<uint16_t> zeros(p.entry_bytes / 2, 0);
  std::vector<uint16_t> half(p.entry_bytes / 2);
  const size_t B = static_cast<size_t>(opt.batch), T = todo.size();
  const int64_t per = p.C * p.gh * p.gw;
  std::future<LoadedBatch> next;
  if (T > 0)
    next = std::async(std::launch::async, load_batch, std::cref(load), std::cref(images), std::cref(todo), size_t{0},
                      std::min(B, T), p.S);
  for (size_t b0 = 0; b0 < T; b0 += B) {
    const size_t b1 = std::min(b0 + B, T);
    LoadedBatch batch = next.get();
    if (!batch.stop.empty())
      throw CacheError("oracle cache " + p.dir + ": " + batch.stop +
                       "; that is not a fault of the image, so nothing was recorded for it: free memory or other "
                       "resources (or lower --imgsz / --batch) and run cache-oracle again to retry");
    if (b1 < T)
      next = std::async(std::launch::async, load_batch, std::cref(load), std::cref(images), std::cref(todo), b1,
                        std::min(b1 + B, T), p.S);
    std::vector<int64_t> ok;  // global indices of the loaded images
    for (size_t t = b0; t < b1; ++t)
      if (batch.items[t - b0].image.defined()) ok.push_back(todo[t]);
    Tensor feats;
    if (!ok.empty()) {
      try {
        Tensor x = Tensor::empty({static_cast<int64_t>(ok.size()), 3, p.S, p.S});
        size_t j = 0;
        for (size_t t = b0; t < b1; ++t)
          if (batch.items[t - b0].image.defined())
            std::memcpy(x.data<float>() + j++ * 3 * p.S * p.S, batch.items[t - b0].image.data<float>(),
                        sizeof(float) * 3 * p.S * p.S);
        feats = oracle.compute(x);
      } catch (const std::bad_alloc&) {
        throw CacheError("oracle cache " + p.dir + ": the oracle " + oracle.info().name + " ran out of memory on " +
                         std::to_string(ok.size()) + " images at imgsz " + std::to_string(p.S) + " (" +
                         key_list(images, ok) + "); nothing was recorded for them: lower --batch (or --imgsz) and "
                         "run cache-oracle again");
      }
      const Shape want{static_cast<int64_t>(ok.size()), p.C, p.gh, p.gw};
      if (feats.shape() != want || feats.dtype() != DType::f32 || !feats.is_contiguous())
        throw CacheError("oracle " + oracle.info().name + " returned " + shape_str(feats.shape()) + ", expected " +
                         shape_str(want));
    }
    size_t j = 0;
    for (size_t t = b0; t < b1; ++t) {
      const int64_t i = todo[t], slot = i - first;
      const CacheImage& im = images[static_cast<size_t>(i)];
      Record& r = h.records[static_cast<size_t>(slot)];
      const Loaded& l = batch.items[t - b0];
      if (!l.image.defined()) {
        r.status = 1;
        r.checksum = fnv1a64(zeros.data(), p.entry_bytes);
        errors[im.key] = l.error;
        ++rep.failed;
        std::fprintf(stderr, "%swarning: %s: %s (no oracle features cached)\n",
                     cache_ranks::rank_prefix(dist::world()).c_str(), im.path.c_str(), l.error.c_str());
      } else {
        const float* f = feats.data<float>() + static_cast<int64_t>(j++) * per;
        for (int64_t e = 0; e < per; ++e) {
          half[static_cast<size_t>(e)] = core::float_to_half(f[e]);
          rep.overflowed += (half[static_cast<size_t>(e)] & 0x7FFFu) == 0x7C00u;
        }
        r.status = 0;
        r.checksum = fnv1a64(half.data(), p.entry_bytes);
        pwrite_all(half.data(), p.entry_bytes, h.data_offset + p.entry_bytes * static_cast<uint64_t>(slot));
        errors.erase(im.key);
      }
      r.stamp = stamp_of(im);
      ++rep.computed;
      if (bar) bar->advance();
      if (opt.after_image) opt.after_image(rep.computed);
    }
  }
  const std::string head = encode_header(h);
  pwrite_all(head.data(), head.size(), 0);
  if (::fsync(tmp.fd) != 0) throw CacheError("oracle cache: " + util::write_error_message(path, errno));
  ::close(tmp.fd);
  tmp.fd = -1;
  try {
    util::commit_file(tmp.path, path);  // the rename, with the kill-test fault hook (util/atomic_file.h)
  } catch (const std::exception& e) {
    throw CacheError(std::string("oracle cache: ") + e.what());
  }
  tmp.committed = true;
  fsync_dir(p.dir);
}

}  // namespace auxft::oracle::cache_writer
