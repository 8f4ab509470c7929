#include "train/ddp_config.h"

#include <fstream>
#include <iterator>
#include <sstream>
#include <stdexcept>

#include "util/sha256.h"

namespace auxft::train {
namespace {

std::string file_digest(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw std::runtime_error(path + ": cannot read (needed for the data-parallel configuration check)");
  const std::string bytes((std::istreambuf_iterator<char>(f)), {});
  return util::sha256_hex(bytes.data(), bytes.size());
}

// What a mismatch of each item means.
std::string advice(const std::string& item) {
  if (item == "binary") return "every rank must run the same auxft build";
  if (item == "options") return "every rank must get the same command line";
  return "every rank must see the same dataset (same files on a shared filesystem)";
}

std::string short_hex(const std::string& digest) { return digest.substr(0, 12); }

}  // namespace

void check_global_batch(int64_t batch, int world_size) {
  if (world_size <= 1) return;
  const std::string n = std::to_string(world_size), b = std::to_string(batch);
  if (batch < world_size)
    throw std::invalid_argument("train: --batch " + b + " (the global batch) is smaller than the " + n +
                                " ranks: every rank needs at least one image per batch");
  if (batch % world_size != 0)
    throw std::invalid_argument("train: --batch " + b + " (the global batch) does not split evenly over " + n +
                                " ranks: use a multiple of " + n);
}

ConfigDigest config_digest(const TrainOptions& opt, int64_t train_images) {
  TrainOptions o = opt;
  o.workers = 0;  // loader threads do not change the result and may differ per machine
  const std::string text = args_yaml_text(o);
  return {{"options", util::sha256_hex(text.data(), text.size())},
          {"data.yaml", file_digest(opt.data)},
          {"train split", std::to_string(train_images) + " images"},
          {"binary", util::sha256_file("/proc/self/exe")}};
}

std::string encode_digest(const ConfigDigest& d) {
  std::string text;
  for (const auto& [item, digest] : d) text += item + "=" + digest + "\n";
  return text;
}

ConfigDigest decode_digest(const std::string& text) {
  ConfigDigest d;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    const size_t eq = line.find('=');
    if (eq != std::string::npos) d.emplace_back(line.substr(0, eq), line.substr(eq + 1));
  }
  return d;
}

std::string compare_digests(const std::vector<ConfigDigest>& per_rank) {
  if (per_rank.empty()) return "";
  const ConfigDigest& ref = per_rank[0];
  for (size_t r = 1; r < per_rank.size(); ++r) {
    const ConfigDigest& d = per_rank[r];
    for (size_t i = 0; i < ref.size(); ++i) {
      const std::string mine = i < d.size() ? d[i].second : "(missing)";
      if (i < d.size() && d[i].first == ref[i].first && mine == ref[i].second) continue;
      const bool hex = ref[i].first != "train split";
      return "rank " + std::to_string(r) + " runs a different " + ref[i].first + " (" +
             (hex ? "sha256 " + short_hex(mine) + "... vs rank 0's " + short_hex(ref[i].second) + "..."
                  : mine + " vs rank 0's " + ref[i].second) +
             "): " + advice(ref[i].first);
    }
  }
  return "";
}

}  // namespace auxft::train
