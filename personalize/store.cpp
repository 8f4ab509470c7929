// Prototype store (see store.h).
#include "personalize/store.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

namespace auxft::personalize {
namespace {

using nlohmann::json;

bool all_finite(const std::vector<float>& v) {
  for (float x : v)
    if (!std::isfinite(x)) return false;
  return true;
}

}  // namespace

const StoreInstance& PrototypeStore::enroll(const std::string& name, int coarse, const std::string& coarse_name,
                                            const std::vector<float>& v) {
  if (name.empty()) throw StoreError("enroll: empty instance name");
  if (v.empty() || !all_finite(v)) throw StoreError("enroll '" + name + "': empty or non-finite feature vector");
  if (dim == 0) dim = static_cast<int64_t>(v.size());
  if (static_cast<int64_t>(v.size()) != dim)
    throw StoreError("enroll '" + name + "': vector of length " + std::to_string(v.size()) + ", the store holds " +
                     std::to_string(dim));
  for (StoreInstance& s : instances)
    if (s.name == name) {
      if (s.coarse != coarse)
        throw StoreError("enroll '" + name + "': enrolled as coarse class " + std::to_string(s.coarse) + ", not " +
                         std::to_string(coarse));
      Prototype p{s.coarse, s.fine, s.count, s.mean};
      running_mean_update(p, v);
      s.count = p.count;
      s.mean = p.mean;
      return s;
    }
  int next = 0;
  for (const StoreInstance& s : instances) next = std::max(next, s.fine + 1);
  instances.push_back({name, next, coarse, coarse_name, 1, v});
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
  for (const StoreInstance& s : instances)
    j["instances"].push_back({{"name", s.name},
                              {"fine", s.fine},
                              {"coarse", s.coarse},
                              {"coarse_name", s.coarse_name},
                              {"count", s.count},
                              {"mean", s.mean}});
  const std::filesystem::path target(path);
  if (target.has_parent_path()) std::filesystem::create_directories(target.parent_path());
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw StoreError("cannot write " + tmp);
    out << j.dump(1) << "\n";
    out.flush();
    if (!out) throw StoreError("cannot write " + tmp);
  }
  std::error_code ec;
  std::filesystem::rename(tmp, target, ec);
  if (ec) {
    std::filesystem::remove(tmp);
    throw StoreError("cannot rename " + tmp + " to " + path + ": " + ec.message());
  }
}

PrototypeStore PrototypeStore::load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw StoreError(path + ": cannot open the prototype store");
  json j;
  try {
    j = json::parse(in);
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
    s.dim = j.at("dim").get<int64_t>();
    if (s.dim < 0) fail("negative dim");
    std::set<std::string> names;
    std::set<int> fines;
    for (const json& e : j.at("instances")) {
      StoreInstance i;
      i.name = e.at("name").get<std::string>();
      i.fine = e.at("fine").get<int>();
      i.coarse = e.at("coarse").get<int>();
      i.coarse_name = e.value("coarse_name", "");
      i.count = e.at("count").get<int64_t>();
      i.mean = e.at("mean").get<std::vector<float>>();
      const std::string who = "instance '" + i.name + "'";
      if (i.name.empty()) fail("an instance has an empty name");
      if (!names.insert(i.name).second) fail(who + " appears twice");
      if (i.fine < 0 || !fines.insert(i.fine).second) fail(who + ": fine id " + std::to_string(i.fine) + " negative or repeated");
      if (i.coarse < 0) fail(who + ": negative coarse class");
      if (i.count < 1) fail(who + ": count " + std::to_string(i.count) + " < 1");
      if (static_cast<int64_t>(i.mean.size()) != s.dim)
        fail(who + ": vector of length " + std::to_string(i.mean.size()) + ", dim is " + std::to_string(s.dim));
      if (!all_finite(i.mean)) fail(who + ": non-finite values");
      s.instances.push_back(std::move(i));
    }
  } catch (const StoreError&) {
    throw;
  } catch (const std::exception& e) {
    fail(std::string("malformed entry: ") + e.what());
  }
  return s;
}

}  // namespace auxft::personalize
