// The start-of-run checks of data-parallel training: the global batch must
// split evenly over the ranks, and every rank must run the same
// configuration: the same options, the same data.yaml contents and train
// split, the same binary. Each rank describes its configuration as named
// digests; rank 0 compares them (after an allgather) and a mismatch aborts
// the job naming the rank and the item.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "train/train_options.h"

namespace auxft::train {

// Throws std::invalid_argument naming both numbers when `batch` (the GLOBAL
// batch) is smaller than the world size or not a multiple of it.
void check_global_batch(int64_t batch, int world_size);

// One rank's configuration: (item, digest) pairs, in a fixed item order.
using ConfigDigest = std::vector<std::pair<std::string, std::string>>;

// options: sha256 of the resolved options (args.yaml text); data.yaml: of the
// file's bytes; train split: its image count; binary: sha256 of /proc/self/exe.
ConfigDigest config_digest(const TrainOptions& opt, int64_t train_images);

// One line per item, "item=digest", for the allgather; and back.
std::string encode_digest(const ConfigDigest& d);
ConfigDigest decode_digest(const std::string& text);

// "" when every rank's digest equals rank 0's; otherwise a message naming the
// first rank and item that differ, e.g. "rank 1 runs a different data.yaml
// (sha256 ab12... vs rank 0's 34cd...): every rank must see the same ...".
std::string compare_digests(const std::vector<ConfigDigest>& per_rank);

}  // namespace auxft::train
