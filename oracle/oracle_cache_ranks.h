// The oracle cache written by the N ranks of an mpirun job (internal to
// oracle/oracle_cache_writer.cpp; docs/oracle_cache.md, "Several processes").
//
// Shard k belongs to rank k % N, so which bytes go into which file never
// depends on N: the layout stays the pure function of (configuration, image
// list, image contents) that a one-process run writes, and a job killed with
// one N resumes with any other. Rank 0 alone locks and cleans the folder and
// writes the manifest; the others write their own shards only. Everything
// here is the one-process identity when the world has one rank.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "dist/process_group.h"
#include "oracle/oracle_cache.h"

namespace auxft::oracle::cache_ranks {

inline bool owns_shard(const dist::ProcessGroup& g, int64_t k) { return k % g.size() == g.rank(); }

// "rank R: " in a job of several ranks, "" for one process (warning prefixes).
std::string rank_prefix(const dist::ProcessGroup& g);

// What every rank must agree on before anything is written, one line per
// setting and per image (key, size, mtime, splits).
std::string plan_text(const std::string& dir, const std::string& fingerprint, const CacheWriteOptions& opt,
                      const std::vector<CacheImage>& images);

// Compares the ranks' plan_text (by SHA-256; the texts themselves travel only
// when they differ). On a difference rank 0 throws a CacheError naming the
// first rank that differs and its first differing line; the other ranks wait
// for the abort that the caller of rank 0 raises (dist::ProcessGroup::abort).
void check_same_plan(const dist::ProcessGroup& g, const std::string& text);

// What one rank found or did with its shards; merge() joins them.
struct RankTally {
  std::vector<int64_t> complete;               // shards complete on disk
  std::map<std::string, std::string> errors;   // key -> reason of a failed entry
  CacheWriteReport counts;                     // computed, reused, failed, corrupt, shards_*, overflowed
  int64_t todo = 0;                            // entries still to compute
};

// Every rank's tally, merged on every rank: complete lists joined (sorted),
// errors united, counters summed.
RankTally merge(const dist::ProcessGroup& g, const RankTally& mine);

}  // namespace auxft::oracle::cache_ranks
