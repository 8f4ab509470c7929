// Writing and resuming the oracle cache (see oracle/oracle_cache.h,
// docs/oracle_cache.md).
//
// Run order: lock the folder, drop temp files of killed runs, decide for
// every shard what of the file on disk can be kept (its header must match the
// plan: same configuration fingerprint, position and per-image stamps; then
// each entry whose checksum verifies is kept), then compute the rest in
// order, each shard as temp file -> fsync -> rename -> manifest rewrite
// (the steps: oracle/oracle_cache_writer_steps.h; the plan and the
// configuration check: oracle/oracle_cache_plan.cpp).
#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <memory>
#include <map>
#include <thread>

#include "oracle/oracle_cache_ranks.h"
#include "oracle/oracle_cache_writer_steps.h"
#include "util/write_error.h"

namespace auxft::oracle {

using namespace cache_format;
using namespace cache_writer;

namespace {

// Holds an exclusive flock on CACHE/.lock for the writer's lifetime. On a
// read-only disk the existing lock file is locked through a read-only
// descriptor (flock needs no write access), and with no lock file there is
// none to take: this run can then only verify a complete cache, and any
// write it tries fails naming the file (util/write_error.h).
class DirLock {
 public:
  explicit DirLock(const std::string& dir) {
    const std::string path = dir + "/.lock";
    fd_ = ::open(path.c_str(), O_CREAT | O_RDWR | O_CLOEXEC, 0644);
    if (fd_ < 0 && errno == EROFS) {
      fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
      if (fd_ < 0 && errno == ENOENT) return;
    }
    if (fd_ < 0) throw CacheError("oracle cache: " + util::write_error_message(path, errno));
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      ::close(fd_);
      throw CacheError("oracle cache " + dir + " is being written by another cache-oracle run");
    }
  }
  ~DirLock() {
    if (fd_ >= 0) ::close(fd_);  // releases the lock
  }
  DirLock(const DirLock&) = delete;
  DirLock& operator=(const DirLock&) = delete;

 private:
  int fd_ = -1;
};

// The reasons of the earlier run's failed entries, read by rank 0, for every
// rank. The other ranks wait here until rank 0 has cleaned the folder.
std::map<std::string, std::string> broadcast_errors(const dist::ProcessGroup& g,
                                                    const std::map<std::string, std::string>& errors) {
  if (g.size() == 1) return errors;
  std::string s = g.is_main() ? json(errors).dump() : std::string();
  g.broadcast(s);
  return json::parse(s).get<std::map<std::string, std::string>>();
}

// Checks this rank's shards against the plan (a full read of each): what can
// be kept, and the kept failed entries with their reasons.
cache_ranks::RankTally check_own_shards(const Plan& p, const std::vector<CacheImage>& images,
                                        const std::map<std::string, std::string>& old_errors,
                                        std::vector<ShardCheck>& checks, const dist::ProcessGroup& g) {
  cache_ranks::RankTally t;
  for (int64_t k = 0; k < p.shards; ++k) {
    if (!cache_ranks::owns_shard(g, k)) continue;
    ShardCheck& c = checks[static_cast<size_t>(k)];
    try {
      c = check_shard(p, k, images, old_errors);
    } catch (const CacheError& e) {
      throw CacheError("oracle cache " + p.dir + ": " + e.what());
    }
    t.counts.corrupt += c.corrupt;
    if (c.all_kept()) {
      t.complete.push_back(k);
      ++t.counts.shards_reused;
    }
    const int64_t n = p.shard_count(k, static_cast<int64_t>(images.size()));
    t.counts.reused += c.kept();
    t.todo += n - c.kept();
    // Kept failed entries keep their reasons (check_shard keeps only those that have one).
    for (int64_t j = 0; j < n && c.usable; ++j) {
      const std::string& key = images[static_cast<size_t>(k * p.shard_size + j)].key;
      const auto reason = old_errors.find(key);
      if (c.keep[static_cast<size_t>(j)] && c.header.records[static_cast<size_t>(j)].status != 0 &&
          reason != old_errors.end()) {
        t.errors[key] = reason->second;
        ++t.counts.failed;
      }
    }
  }
  return t;
}

// The failed entries of this rank's shards.
std::map<std::string, std::string> own_errors(const Plan& p, const std::vector<CacheImage>& images,
                                              const std::map<std::string, std::string>& errors,
                                              const dist::ProcessGroup& g) {
  std::map<std::string, std::string> out;
  for (int64_t k = 0; k < p.shards; ++k) {
    if (!cache_ranks::owns_shard(g, k)) continue;
    for (int64_t j = 0; j < p.shard_count(k, static_cast<int64_t>(images.size())); ++j) {
      const std::string& key = images[static_cast<size_t>(k * p.shard_size + j)].key;
      if (auto it = errors.find(key); it != errors.end()) out[key] = it->second;
    }
  }
  return out;
}

// Rank 0, before the final manifest of a job of several ranks: every shard
// must be there, at its planned size, else the other ranks wrote into a
// folder rank 0 does not see (no shared filesystem). Retried for a few
// seconds, as a network filesystem may show another host's rename late.
void check_shards_visible(const Plan& p, int64_t n_images, int ranks) {
  for (int64_t k = 0; k < p.shards; ++k) {
    const std::string path = p.dir + "/" + shard_name(k);
    const uint64_t n = static_cast<uint64_t>(p.shard_count(k, n_images));
    const uint64_t want = data_offset_for(n) + p.entry_bytes * n;
    for (int attempt = 0;; ++attempt) {
      struct stat st;
      if (::stat(path.c_str(), &st) == 0 && S_ISREG(st.st_mode) && static_cast<uint64_t>(st.st_size) == want) break;
      if (attempt == 20)
        throw CacheError("oracle cache " + p.dir + ": " + shard_name(k) + ", written by rank " +
                         std::to_string(k % ranks) + ", is missing or incomplete for rank 0: the cache folder must be "
                         "on a filesystem every rank shares (docs/distributed.md)");
      std::this_thread::sleep_for(std::chrono::milliseconds(250));
    }
  }
}

}  // namespace

CacheWriteReport write_oracle_cache(const std::string& dir, const CacheConfig& cfg,
                                    const std::vector<CacheImage>& images, Oracle& oracle,
                                    const CacheWriteOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  const OracleInfo& info = oracle.info();
  if (info.name != cfg.oracle.name || info.weights_hash != cfg.oracle.weights_hash)
    throw CacheError("oracle cache: the configuration names oracle " + cfg.oracle.name + " but got " + info.name);
  CacheConfig checked = cfg;
  checked.oracle.patch = info.patch, checked.oracle.channels = info.channels;
  check_cache_config(checked);
  if (opt.batch < 1) throw CacheError("oracle cache: batch " + std::to_string(opt.batch) + " must be at least 1");
  for (size_t i = 1; i < images.size(); ++i)
    if (!(images[i - 1].key < images[i].key))
      throw CacheError("oracle cache: image keys must be unique and sorted (" + images[i - 1].key + ", " +
                       images[i].key + ")");

  const dist::ProcessGroup& g = dist::world();
  Plan p;
  p.dir = dir;
  p.S = cfg.imgsz, p.C = info.channels, p.gh = cfg.imgsz / info.patch, p.gw = p.gh;
  p.shard_size = cfg.shard_size;
  p.shards = (static_cast<int64_t>(images.size()) + p.shard_size - 1) / p.shard_size;
  p.entry_bytes = static_cast<uint64_t>(2 * p.C * p.gh * p.gw);
  p.config = config_to_json(cfg, p.gh, p.gw);
  p.fp_hex = fingerprint_hex(p.config);
  fingerprint_bytes(p.fp_hex, p.fp);
  cache_ranks::check_same_plan(g, cache_ranks::plan_text(dir, p.fp_hex, opt, images));

  // Rank 0 alone locks the folder, reads what an earlier run left and cleans it.
  std::unique_ptr<DirLock> lock;
  OldManifest old;
  if (g.is_main()) {
    fs::create_directories(dir);
    lock = std::make_unique<DirLock>(dir);
    old = prepare_folder(p, opt);
  }
  const std::map<std::string, std::string> old_errors = broadcast_errors(g, old.errors);

  // Each rank checks its own shards (shard k: rank k % N); rank 0 records the
  // job-wide state before any shard is rewritten.
  std::vector<ShardCheck> checks(static_cast<size_t>(p.shards));
  cache_ranks::RankTally mine = check_own_shards(p, images, old_errors, checks, g);
  const cache_ranks::RankTally start = cache_ranks::merge(g, mine);
  std::vector<bool> complete(static_cast<size_t>(p.shards), false);
  for (int64_t k : start.complete) complete[static_cast<size_t>(k)] = true;
  std::map<std::string, std::string> errors = start.errors;
  if (g.is_main()) write_manifest(p, build_manifest(p, opt, images, errors, complete));
  g.barrier();

  CacheWriteReport rep = mine.counts;
  rep.images = static_cast<int64_t>(images.size());
  rep.shards = p.shards;
  if (g.size() > 1 && g.is_main() && opt.progress && start.todo > 0)
    std::fprintf(stderr, "cache-oracle: %d ranks, %lld images to compute, %lld of them on rank 0 (the bar shows "
                 "rank 0's share)\n", g.size(), static_cast<long long>(start.todo),
                 static_cast<long long>(mine.todo));
  if (mine.todo > 0) {
    const CacheImageLoader load = opt.load ? opt.load : default_cache_loader(cfg);
    std::unique_ptr<Progress> bar;
    if (opt.progress && g.is_main())
      bar = std::make_unique<Progress>("cache-oracle " + info.name + (g.size() > 1 ? " (rank 0)" : ""), mine.todo);
    for (int64_t k = 0; k < p.shards; ++k) {
      if (complete[k] || !cache_ranks::owns_shard(g, k)) continue;
      compute_shard(p, k, images, oracle, opt, load, bar.get(), rep, errors, checks[static_cast<size_t>(k)]);
      complete[k] = true;
      ++rep.shards_written;
      if (g.is_main()) write_manifest(p, build_manifest(p, opt, images, errors, complete));
    }
    if (bar) bar->finish();
  }
  if (g.size() > 1) {
    // The job's result: every rank's counts and failed entries, then rank 0's final manifest.
    mine.counts = rep;
    mine.errors = own_errors(p, images, errors, g);
    const cache_ranks::RankTally all = cache_ranks::merge(g, mine);
    errors = all.errors;
    rep = all.counts;
    rep.images = static_cast<int64_t>(images.size());
    rep.shards = p.shards;
    if (g.is_main() && start.todo > 0) {
      check_shards_visible(p, rep.images, g.size());
      complete.assign(complete.size(), true);
      write_manifest(p, build_manifest(p, opt, images, errors, complete));
    }
  }
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  constexpr size_t kFailedExamples = 5;  // for the summary's WARNING line (apps/cmd_cache_oracle.cpp)
  for (auto it = errors.begin(); it != errors.end() && rep.failed_examples.size() < kFailedExamples; ++it)
    rep.failed_examples.push_back(it->first + ": " + it->second);
  if (rep.images > 0 && rep.failed == rep.images && g.is_main()) {
    const auto& [key, why] = *errors.begin();
    throw CacheError("oracle cache " + dir + ": all " + std::to_string(rep.images) + " images failed (the first, " +
                     key + ": " + why + "); no features are cached: check the dataset's images");
  }
  return rep;
}

}  // namespace auxft::oracle
