// The oracle cache's manifest (oracle/oracle_cache_writer_steps.h): building
// and writing it, reading what an earlier run left, and rank 0's preparation
// of the folder (another configuration refused or overwritten, leftovers of
// killed runs removed).
#include <cstdio>
#include <fstream>
#include <iterator>
#include <system_error>

#include "oracle/oracle_cache_writer_steps.h"

namespace auxft::oracle::cache_writer {

using namespace cache_format;

json build_manifest(const Plan& p, const CacheWriteOptions& opt, const std::vector<CacheImage>& images,
                    const std::map<std::string, std::string>& errors, const std::vector<bool>& complete) {
  json m;
  m["format"] = kFormatName;
  m["version"] = kVersion;
  m["config"] = p.config;
  m["fingerprint"] = p.fp_hex;
  m["data"] = {{"yaml", opt.data_yaml}, {"root", opt.data_root}, {"splits", opt.splits}};
  json entries = json::array();
  for (const auto& im : images) {
    json e = {{"key", im.key}, {"size", im.size}, {"mtime_ns", im.mtime_ns}, {"splits", im.splits}};
    if (auto it = errors.find(im.key); it != errors.end()) e["error"] = it->second;
    entries.push_back(std::move(e));
  }
  m["entries"] = std::move(entries);
  json shards = json::array();
  bool all = true;
  for (int64_t k = 0; k < p.shards; ++k) {
    shards.push_back({{"file", shard_name(k)},
                      {"first", k * p.shard_size},
                      {"count", p.shard_count(k, static_cast<int64_t>(images.size()))},
                      {"complete", static_cast<bool>(complete[k])}});
    all = all && complete[k];
  }
  m["shards"] = std::move(shards);
  m["complete"] = all;
  return m;
}

namespace {

bool file_holds(const std::string& path, const std::string& bytes) {
  std::error_code ec;
  const uintmax_t size = fs::file_size(path, ec);
  if (ec || size != bytes.size()) return false;
  std::ifstream in(path, std::ios::binary);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return text == bytes;  // a failed read gives fewer bytes
}

}  // namespace

// A manifest that already holds these bytes is left alone: a rerun on a
// complete cache writes nothing, so it also verifies a cache on a read-only disk.
void write_manifest(const Plan& p, const json& m) {
  const std::string path = p.dir + "/" + kManifest;
  const std::string bytes = m.dump(1) + "\n";
  if (file_holds(path, bytes)) return;
  write_durable(path, bytes);
}

namespace {

// Reads the manifest an earlier run left. One that cannot be used (malformed
// JSON, fields of the wrong type) is treated as lost, with a warning: the
// shards are then verified one by one. Throws CacheError when the path is
// not a regular file.
OldManifest read_old_manifest(const std::string& path) {
  OldManifest old;
  if (!fs::exists(path)) return old;
  const std::string text = read_regular_file(path);
  try {
    const json j = json::parse(text);
    if (!j.is_object() || j.value("format", "") != kFormatName) return old;
    old.fingerprint = j.at("fingerprint").get<std::string>();
    old.config = j.value("config", json::object());
    for (const auto& e : j.value("entries", json::array()))
      if (e.contains("error")) old.errors[e.at("key").get<std::string>()] = e.at("error").get<std::string>();
    old.present = true;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "warning: %s cannot be used (%s); verifying the shards one by one\n", path.c_str(), e.what());
    return OldManifest{};
  }
  return old;
}

// Leftovers of killed runs and shards beyond the plan.
void clean_dir(const Plan& p) {
  for (const auto& e : fs::directory_iterator(p.dir)) {
    const std::string name = e.path().filename().string();
    const bool temp = name.find(".tmp.") != std::string::npos;
    bool extra = false;
    if (name.size() == 15 && name.rfind("shard-", 0) == 0 && name.substr(11) == ".bin") {
      try {
        extra = std::stoll(name.substr(6, 5)) >= p.shards;
      } catch (const std::exception&) {
      }
    }
    if (temp || extra) fs::remove(e.path());
  }
}

}  // namespace

// Rank 0's preparation of the folder: the earlier run's manifest (a cache of
// another configuration is refused, or removed with --overwrite), then the
// leftovers of killed runs.
OldManifest prepare_folder(const Plan& p, const CacheWriteOptions& opt) {
  const std::string manifest_path = p.dir + "/" + kManifest;
  OldManifest old;
  try {
    old = read_old_manifest(manifest_path);
  } catch (const CacheError& e) {
    throw CacheError("oracle cache " + p.dir + ": " + e.what());
  }
  if (old.present && old.fingerprint != p.fp_hex) {
    if (!opt.overwrite) {
      std::string diff;
      for (const auto& op : json::diff(old.config, p.config)) {
        diff += (diff.empty() ? "" : "; ") + op.value("path", std::string()) + " -> " + op.value("value", json()).dump();
      }
      throw CacheError("oracle cache " + p.dir + " was made with another configuration (" + diff +
                       "); choose another --out, or --overwrite to replace it");
    }
    for (const auto& e : fs::directory_iterator(p.dir))
      if (e.path().filename().string().rfind("shard-", 0) == 0) fs::remove(e.path());
    fs::remove(manifest_path);
    old = OldManifest{};
  }
  clean_dir(p);
  return old;
}

}  // namespace auxft::oracle::cache_writer
