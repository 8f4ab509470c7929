// Prototype store (see store.h).
#include "personalize/store.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cfloat>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <system_error>

#include "util/atomic_file.h"
#include "util/printable.h"
#include "util/write_error.h"

namespace auxft::personalize {
namespace {

using nlohmann::json;

bool all_finite(const std::vector<float>& v) {
  for (float x : v)
    if (!std::isfinite(x)) return false;
  return true;
}

// e[key] when it is an integer in [lo, hi] (0 <= lo <= hi), else nullopt and
// *why = "<what> V is not ..." (a float, a string, a number out of range).
std::optional<int64_t> bounded_integer(const json& e, const char* key, const std::string& what, int64_t lo, int64_t hi,
                                       std::string* why) {
  const json& v = e.at(key);
  if (!v.is_number_integer()) {
    *why = what + " " + v.dump() + " is not an integer";
    return std::nullopt;
  }
  // Read unsigned values as unsigned: one above INT64_MAX would wrap in get<int64_t>().
  const bool in_range = v.is_number_unsigned()
                            ? v.get<uint64_t>() >= static_cast<uint64_t>(lo) && v.get<uint64_t>() <= static_cast<uint64_t>(hi)
                            : v.get<int64_t>() >= lo && v.get<int64_t>() <= hi;
  if (!in_range) {
    *why = what + " " + v.dump() + " is not in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    return std::nullopt;
  }
  return v.get<int64_t>();
}

// Why `name` cannot be a `what` ("instance name", "coarse name"; "" when it
// can): longer than kMaxNameBytes, or holding a control byte (it is printed
// and drawn).
std::string label_error(const std::string& name, const std::string& what) {
  if (name.size() > PrototypeStore::kMaxNameBytes)
    return what + " of " + std::to_string(name.size()) + " bytes, at most " +
           std::to_string(PrototypeStore::kMaxNameBytes) + " are allowed";
  for (unsigned char c : name)
    if (c < 0x20 || c == 0x7f) {
      char hex[8];
      std::snprintf(hex, sizeof hex, "0x%02x", c);
      return what + " '" + util::printable(name) + "' holds the control character " + hex;
    }
  return "";
}

// Why `name` cannot be an instance name: empty, or label_error's rules.
std::string name_error(const std::string& name) {
  return name.empty() ? "empty instance name" : label_error(name, "instance name");
}

// The store file's bytes: a regular file (a FIFO would block the read) of
// at most kMaxStoreBytes, checked before it is read.
std::string read_store_text(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::file_status st = fs::status(path, ec);
  if (ec || !fs::exists(st)) throw StoreError(path + ": cannot open the prototype store");
  if (!fs::is_regular_file(st)) throw StoreError(path + ": not a regular file");
  const uintmax_t size = fs::file_size(path, ec);
  if (ec) throw StoreError(path + ": cannot open the prototype store: " + ec.message());
  if (size > PrototypeStore::kMaxStoreBytes)
    throw StoreError(path + ": " + std::to_string(size) + " bytes, larger than the limit of a prototype store (" +
                     std::to_string(PrototypeStore::kMaxStoreBytes) + " bytes)");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw StoreError(path + ": cannot open the prototype store");
  std::string text(static_cast<size_t>(size), '\0');
  in.read(text.data(), static_cast<std::streamsize>(size));
  text.resize(static_cast<size_t>(in.gcount()));
  return text;
}

// e["mean"] as floats: an array of dim numbers, each a finite float (a
// double beyond the float range would be undefined behaviour to convert).
std::optional<std::vector<float>> read_mean(const json& e, int64_t dim, std::string* why) {
  const json& m = e.at("mean");
  if (!m.is_array() || static_cast<int64_t>(m.size()) != dim) {
    *why = "vector of length " + (m.is_array() ? std::to_string(m.size()) : std::string(m.type_name())) +
           ", dim is " + std::to_string(dim);
    return std::nullopt;
  }
  std::vector<float> out(m.size());
  for (size_t d = 0; d < m.size(); ++d) {
    const bool ok = m[d].is_number() && std::isfinite(m[d].get<double>()) &&
                    std::fabs(m[d].get<double>()) <= static_cast<double>(FLT_MAX);
    if (!ok) {
      *why = "non-finite values (mean[" + std::to_string(d) + "] " + m[d].dump() + ")";
      return std::nullopt;
    }
    out[d] = static_cast<float>(m[d].get<double>());
  }
  return out;
}

// create_directories(dir), a failure worded like every failed write
// (util/write_error.h): "read-only file system writing <dir>".
void make_parent_folder(const std::filesystem::path& file) {
  if (!file.has_parent_path()) return;
  std::error_code ec;
  std::filesystem::create_directories(file.parent_path(), ec);
  if (ec) throw StoreError(util::write_error_message(file.parent_path(), ec.value()));
}

std::string instance_list(const std::vector<StoreInstance>& instances) {
  if (instances.empty()) return "the store is empty";
  std::string s = "instances:";
  for (const StoreInstance& i : instances) s += " '" + i.name + "'";
  return s;
}

}  // namespace

std::string utc_timestamp() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

const StoreInstance* PrototypeStore::find(const std::string& name) const {
  for (const StoreInstance& s : instances)
    if (s.name == name) return &s;
  return nullptr;
}

void PrototypeStore::remove(const std::string& name) {
  const auto it = std::find_if(instances.begin(), instances.end(), [&](const StoreInstance& s) { return s.name == name; });
  if (it == instances.end()) throw StoreError("no instance '" + name + "' (" + instance_list(instances) + ")");
  instances.erase(it);
}

void PrototypeStore::rename(const std::string& from, const std::string& to) {
  if (const std::string why = name_error(to); !why.empty()) throw StoreError("rename '" + from + "': " + why);
  if (!find(from)) throw StoreError("no instance '" + from + "' (" + instance_list(instances) + ")");
  if (from != to && find(to)) throw StoreError("rename '" + from + "': an instance '" + to + "' exists already");
  for (StoreInstance& s : instances)
    if (s.name == from) s.name = to;
}

const StoreInstance& PrototypeStore::enroll(const std::string& name, int coarse, const std::string& coarse_name,
                                            const std::vector<float>& v) {
  if (const std::string why = name_error(name); !why.empty()) throw StoreError("enroll: " + why);
  // The coarse name comes from the model's class names: refused here, not when the store is next loaded.
  if (const std::string why = label_error(coarse_name, "coarse name"); !why.empty())
    throw StoreError("enroll '" + name + "': " + why);
  if (v.empty() || !all_finite(v)) throw StoreError("enroll '" + name + "': empty or non-finite feature vector");
  if (static_cast<int64_t>(v.size()) > kMaxDim)
    throw StoreError("enroll '" + name + "': vector of length " + std::to_string(v.size()) + ", at most " +
                     std::to_string(kMaxDim));
  if (dim == 0) dim = static_cast<int64_t>(v.size());
  if (static_cast<int64_t>(v.size()) != dim)
    throw StoreError("enroll '" + name + "': vector of length " + std::to_string(v.size()) + ", the store holds " +
                     std::to_string(dim));
  for (StoreInstance& s : instances)
    if (s.name == name) {
      if (s.coarse != coarse)
        throw StoreError("enroll '" + name + "': enrolled as coarse class " + std::to_string(s.coarse) + ", not " +
                         std::to_string(coarse));
      if (s.count >= kMaxCount)
        throw StoreError("enroll '" + name + "': count " + std::to_string(s.count) + " is at the limit of " +
                         std::to_string(kMaxCount) + " vectors per instance");
      Prototype p{s.coarse, s.fine, s.count, s.mean};
      running_mean_update(p, v);
      s.count = p.count;
      s.mean = p.mean;
      s.updated = utc_timestamp();
      return s;
    }
  int64_t next = 0;  // int64: fine + 1 of an instance built in memory may not fit an int
  for (const StoreInstance& s : instances) next = std::max(next, static_cast<int64_t>(s.fine) + 1);
  if (next >= kMaxFine)
    throw StoreError("enroll '" + name + "': no fine id left (the next would be " + std::to_string(next) +
                     ", fine ids are < " + std::to_string(kMaxFine) + ")");
  const std::string now = utc_timestamp();
  instances.push_back({name, static_cast<int>(next), coarse, coarse_name, 1, now, now, v});
  return instances.back();
}

std::vector<Prototype> PrototypeStore::prototypes(bool with_fallback) const {
  std::vector<Prototype> out;
  std::map<int, Prototype> fallback;
  std::vector<int> order;
  for (const StoreInstance& s : instances) {
    if (with_fallback) {
      auto [it, fresh] = fallback.try_emplace(s.coarse, Prototype{s.coarse, kNoFine, 0, std::vector<float>(dim, 0.0f)});
      if (fresh) order.push_back(s.coarse);
      Prototype& f = it->second;
      for (int64_t d = 0; d < dim; ++d)
        f.mean[d] = static_cast<float>((static_cast<double>(f.mean[d]) * f.count + static_cast<double>(s.mean[d]) * s.count) /
                                       static_cast<double>(f.count + s.count));
      f.count += s.count;
    }
  }
  for (int c : order) out.push_back(fallback[c]);
  for (const StoreInstance& s : instances) out.push_back({s.coarse, s.fine, s.count, s.mean});
  return out;
}

const StoreInstance* PrototypeStore::find_fine(int fine) const {
  for (const StoreInstance& s : instances)
    if (s.fine == fine) return &s;
  return nullptr;
}

void PrototypeStore::save(const std::string& path) const {
  json j;
  j["format"] = kFormat;
  j["model_sha256"] = model_sha256;
  j["features"] = features;
  j["pool"] = pool;
  j["dim"] = dim;
  j["instances"] = json::array();
  for (const StoreInstance& s : instances) {
    json e = {{"name", s.name}, {"fine", s.fine}, {"coarse", s.coarse}, {"coarse_name", s.coarse_name}, {"count", s.count}};
    if (!s.enrolled.empty()) e["enrolled"] = s.enrolled;
    if (!s.updated.empty()) e["updated"] = s.updated;
    e["mean"] = s.mean;
    j["instances"].push_back(std::move(e));
  }
  const std::filesystem::path target(path);
  make_parent_folder(target);
  try {
    util::write_file_atomic(target, j.dump(1) + "\n");
  } catch (const std::exception& e) {
    throw StoreError(e.what());
  }
}

PrototypeStore PrototypeStore::load(const std::string& path) {
  const std::string text = read_store_text(path);
  json j;
  try {
    j = json::parse(text);
  } catch (const std::exception& e) {
    throw StoreError(path + ": not valid JSON: " + e.what());
  }
  auto fail = [&](const std::string& why) { throw StoreError(path + ": " + why); };
  if (!j.is_object() || j.value("format", "") != kFormat) fail(std::string("not a prototype store (format != ") + kFormat + ")");
  PrototypeStore s;
  try {
    s.model_sha256 = j.at("model_sha256").get<std::string>();
    s.features = j.at("features").get<std::string>();
    s.pool = j.at("pool").get<std::string>();
    const json& list = j.at("instances");
    if (!list.is_array()) fail("instances: expected an array, got " + std::string(list.type_name()));
    if (list.size() > static_cast<size_t>(kMaxFine))
      fail(std::to_string(list.size()) + " instances, at most " + std::to_string(kMaxFine) + " are allowed");
    std::string why;
    const std::optional<int64_t> dim = bounded_integer(j, "dim", "dim", list.empty() ? 0 : 1, kMaxDim, &why);
    if (!dim) fail(why);
    s.dim = *dim;
    std::set<std::string> names;
    std::set<int> fines;
    for (size_t index = 0; index < list.size(); ++index) {
      const json& e = list[index];
      const std::string at = "instances[" + std::to_string(index) + "]";
      StoreInstance i;
      if (!e.is_object() || !e.contains("name") || !e["name"].is_string()) fail(at + ": no name string");
      i.name = e["name"].get<std::string>();
      if (const std::string bad = name_error(i.name); !bad.empty()) fail(at + ": " + bad);
      const std::string who = "instance '" + i.name + "' (" + at + ")";
      if (!names.insert(i.name).second) fail(who + " appears twice");
      auto integer = [&](const char* key, const std::string& what, int64_t lo, int64_t hi) {
        const std::optional<int64_t> v = bounded_integer(e, key, what, lo, hi, &why);
        if (!v) fail(who + ": " + why);
        return *v;
      };
      i.fine = static_cast<int>(integer("fine", "fine id", 0, kMaxFine - 1));
      i.coarse = static_cast<int>(integer("coarse", "coarse class", 0, INT_MAX));
      i.count = integer("count", "count", 1, kMaxCount);
      i.coarse_name = e.value("coarse_name", "");
      if (const std::string bad = label_error(i.coarse_name, "coarse name"); !bad.empty()) fail(who + ": " + bad);
      i.enrolled = e.value("enrolled", "");
      i.updated = e.value("updated", "");
      if (!fines.insert(i.fine).second) fail(who + ": fine id " + std::to_string(i.fine) + " repeated");
      std::optional<std::vector<float>> mean = read_mean(e, s.dim, &why);
      if (!mean) fail(who + ": " + why);
      i.mean = std::move(*mean);
      s.instances.push_back(std::move(i));
    }
  } catch (const StoreError&) {
    throw;
  } catch (const std::exception& e) {
    fail(std::string("malformed entry: ") + e.what());
  }
  return s;
}

StoreLock::StoreLock(const std::string& store_path) {
  const std::filesystem::path lock_path(store_path + ".lock");
  make_parent_folder(lock_path);
  // Creating the lock file is the first write of an update: a full or
  // read-only disk is reported here, worded like every failed write.
  fd_ = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0) throw StoreError(util::write_error_message(lock_path, errno));
  int rc;
  do rc = ::flock(fd_, LOCK_EX);
  while (rc != 0 && errno == EINTR);
  if (rc != 0) {
    const int err = errno;
    ::close(fd_);
    throw StoreError("cannot lock " + lock_path.string() + ": " + std::strerror(err));
  }
}

StoreLock::~StoreLock() { ::close(fd_); }  // closing the only descriptor releases the flock

PrototypeStore update_store(const std::string& path, const std::function<void(PrototypeStore&)>& update) {
  const StoreLock lock(path);
  util::remove_stale_temp_files_of(path);  // a killed enroll's half-written store (issue 15 item 4)
  PrototypeStore s = std::filesystem::exists(path) ? PrototypeStore::load(path) : PrototypeStore{};
  try {
    update(s);
  } catch (const StoreError& e) {
    throw StoreError(path + ": " + e.what());
  }
  s.save(path);
  return s;
}

}  // namespace auxft::personalize
