// Agreement and tallies of the ranks writing one oracle cache (see
// oracle/oracle_cache_ranks.h).
#include "oracle/oracle_cache_ranks.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <filesystem>
#include <sstream>

#include "util/sha256.h"

namespace auxft::oracle::cache_ranks {

using nlohmann::json;

std::string rank_prefix(const dist::ProcessGroup& g) {
  return g.size() > 1 ? "rank " + std::to_string(g.rank()) + ": " : "";
}

std::string plan_text(const std::string& dir, const std::string& fingerprint, const CacheWriteOptions& opt,
                      const std::vector<CacheImage>& images) {
  std::ostringstream os;
  os << "out " << std::filesystem::absolute(dir).lexically_normal().string() << "\n"
     << "configuration fingerprint " << fingerprint << "\n"
     << "batch " << opt.batch << "\noverwrite " << opt.overwrite << "\n"
     << "data yaml " << opt.data_yaml << "\ndata root " << opt.data_root << "\nsplits";
  for (const auto& s : opt.splits) os << " " << s;
  os << "\nimages " << images.size() << "\n";
  for (const auto& im : images) {
    os << "image " << im.key << " size " << im.size << " mtime_ns " << im.mtime_ns << " splits";
    for (const auto& s : im.splits) os << " " << s;
    os << "\n";
  }
  return os.str();
}

namespace {

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream is(text);
  for (std::string line; std::getline(is, line);) out.push_back(line);
  return out;
}

// The first line of `a` and `b` that differs among those that start (or do
// not start) with "image ", as " line N: rank 0 has X, rank R has Y", or "".
std::string first_differing_line(const std::vector<std::string>& a, const std::vector<std::string>& b, bool images,
                                 int r) {
  std::vector<size_t> ia, ib;
  for (size_t i = 0; i < a.size(); ++i)
    if ((a[i].rfind("image ", 0) == 0) == images) ia.push_back(i);
  for (size_t i = 0; i < b.size(); ++i)
    if ((b[i].rfind("image ", 0) == 0) == images) ib.push_back(i);
  size_t j = 0;
  while (j < ia.size() && j < ib.size() && a[ia[j]] == b[ib[j]]) ++j;
  if (j == ia.size() && j == ib.size()) return "";
  const auto line = [](const std::vector<std::string>& v, const std::vector<size_t>& idx, size_t j) {
    return j < idx.size() ? "'" + v[idx[j]] + "'" : std::string("nothing");
  };
  return " line " + std::to_string((j < ia.size() ? ia[j] : a.size()) + 1) + ": rank 0 has " + line(a, ia, j) +
         ", rank " + std::to_string(r) + " has " + line(b, ib, j);
}

// Names the first differing setting and the first differing image.
std::string first_difference(const std::string& text0, const std::string& text_r, int r) {
  const auto a = lines_of(text0), b = lines_of(text_r);
  std::string what;
  for (bool images : {false, true}) {
    const std::string d = first_differing_line(a, b, images, r);
    if (!d.empty()) what += (what.empty() ? "" : ";") + std::string(images ? " first image that differs," : " setting,") + d;
  }
  return "rank " + std::to_string(r) + " sees another cache job than rank 0 (every rank must see the same dataset " +
         "files, options and output folder):" + what;
}

}  // namespace

void check_same_plan(const dist::ProcessGroup& g, const std::string& text) {
  if (g.size() == 1) return;
  const std::string mine = util::sha256_hex(text.data(), text.size());
  const std::vector<std::string> digests = g.allgather(mine);
  if (std::all_of(digests.begin(), digests.end(), [&](const std::string& d) { return d == digests[0]; })) return;
  const std::vector<std::string> texts = g.allgather(text);  // only on a mismatch: the first line that differs
  if (g.is_main())
    for (int r = 1; r < g.size(); ++r)
      if (digests[static_cast<size_t>(r)] != digests[0])
        throw CacheError(first_difference(texts[0], texts[static_cast<size_t>(r)], r));
  g.barrier();  // never returns: rank 0's caller aborts the job with its message
  throw CacheError("the ranks see different cache jobs (rank 0 names the difference)");
}

namespace {

json counts_json(const CacheWriteReport& c) {
  return json::array({c.computed, c.reused, c.failed, c.corrupt, c.shards_written, c.shards_reused, c.overflowed});
}

void add_counts(CacheWriteReport& to, const json& c) {
  int64_t* fields[] = {&to.computed, &to.reused, &to.failed, &to.corrupt, &to.shards_written, &to.shards_reused,
                       &to.overflowed};
  for (size_t i = 0; i < std::size(fields); ++i) *fields[i] += c.at(i).get<int64_t>();
}

}  // namespace

RankTally merge(const dist::ProcessGroup& g, const RankTally& mine) {
  if (g.size() == 1) return mine;
  const json j = {{"complete", mine.complete}, {"errors", mine.errors}, {"counts", counts_json(mine.counts)},
                  {"todo", mine.todo}};
  RankTally all;
  for (const std::string& s : g.allgather(j.dump())) {
    const json r = json::parse(s);
    for (int64_t k : r.at("complete").get<std::vector<int64_t>>()) all.complete.push_back(k);
    for (const auto& [key, why] : r.at("errors").items()) all.errors[key] = why.get<std::string>();
    add_counts(all.counts, r.at("counts"));
    all.todo += r.at("todo").get<int64_t>();
  }
  std::sort(all.complete.begin(), all.complete.end());
  return all;
}

}  // namespace auxft::oracle::cache_ranks
