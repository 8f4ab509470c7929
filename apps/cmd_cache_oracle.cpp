// `auxft cache-oracle`: computes the oracle features of every image of a
// YOLO dataset once, into the feature cache the Translator training reads
// (oracle/oracle_cache.h, docs/oracle_cache.md). Resumable: run it again after
// an interruption and it continues with the first unfinished shard; entries
// whose checksum fails are recomputed. Exits non-zero on a transient failure
// (out of memory: nothing recorded, run it again) and when every image failed.
// Under `mpirun -np N` the ranks share the shards (shard k: rank k % N) and
// rank 0 writes the manifest (docs/distributed.md); an error on any rank ends
// the whole job (MPI_Abort) with that rank's message.
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "apps/cli_limits.h"
#include "apps/command.h"
#include "core/kernels/parallel.h"
#include "dist/process_group.h"
#include "oracle/oracle_cache.h"
#include "oracle/oracle.h"

namespace auxft::apps {
namespace {

struct CacheOracleArgs {
  std::string data, oracle = "builtin", weights, out, splits = "train,val", resize = "linear";
  int imgsz = 672;
  int batch = 1;
  int64_t shard_size = 64;
  int threads = 0;
  bool overwrite = false;
  bool allow_outside_root = false;
};

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, ','))
    if (!item.empty()) out.push_back(item);
  return out;
}

// Threads of one rank: --threads, else OMP_NUM_THREADS, else (several ranks
// on this host) the cores shared evenly between them, else all cores.
void choose_threads(int threads) {
  if (threads > 0) return set_num_threads(threads);
  const char* per_host = std::getenv("OMPI_COMM_WORLD_LOCAL_SIZE");
  const long local = per_host ? std::strtol(per_host, nullptr, 10) : 1;
  if (!std::getenv("OMP_NUM_THREADS") && local > 1) set_num_threads(std::max(1, num_threads() / static_cast<int>(local)));
}

// Some images failed (all failing is an error of write_oracle_cache): the
// cache is usable, so exit 0 as ultralytics does for corrupt images, but name
// the count and the first few, each with its reason.
void print_failed_warning(const oracle::CacheWriteReport& rep) {
  std::fprintf(stderr, "WARNING: cache-oracle: %lld of %lld images failed and have no cached features:\n",
               static_cast<long long>(rep.failed), static_cast<long long>(rep.images));
  for (const std::string& e : rep.failed_examples) std::fprintf(stderr, "  %s\n", e.c_str());
  if (rep.failed > static_cast<int64_t>(rep.failed_examples.size()))
    std::fprintf(stderr, "  ... and %lld more (the cache's manifest lists every one)\n",
                 static_cast<long long>(rep.failed - static_cast<int64_t>(rep.failed_examples.size())));
}

void run_cache_oracle(const CacheOracleArgs& a) {
  choose_threads(a.threads);
  const dist::ProcessGroup& g = dist::world();
  const std::vector<std::string> splits = split_list(a.splits);
  if (splits.empty()) throw std::invalid_argument("--splits: no split named");
  std::unique_ptr<oracle::Oracle> oracle = oracle::make_oracle(a.oracle, a.weights);
  const oracle::OracleInfo& info = oracle->info();
  oracle::CacheConfig cfg;
  cfg.oracle = info;
  cfg.imgsz = a.imgsz;
  cfg.resize = a.resize;
  cfg.shard_size = a.shard_size;
  oracle::check_cache_config(cfg);  // --imgsz, --shard-size, --resize, before scanning the dataset

  std::string root;
  const std::vector<oracle::CacheImage> images = oracle::plan_cache_images(a.data, splits, &root, {.allow_outside_root = a.allow_outside_root});
  oracle::CacheWriteOptions opt;
  opt.batch = a.batch;
  opt.overwrite = a.overwrite;
  opt.data_yaml = data::fs::weakly_canonical(a.data).string();
  opt.data_root = root;
  opt.splits = splits;
  if (g.is_main())
    std::fprintf(stderr, "cache-oracle: %zu images (%s) -> %s\n  oracle %s (%s, %s input, %lld x %lld x %lld float16 per image)\n",
               images.size(), a.splits.c_str(), a.out.c_str(), info.name.c_str(), info.output.c_str(),
               info.normalisation.c_str(), static_cast<long long>(info.channels),
               static_cast<long long>(a.imgsz / info.patch), static_cast<long long>(a.imgsz / info.patch));
  const oracle::CacheWriteReport rep = oracle::write_oracle_cache(a.out, cfg, images, *oracle, opt);
  if (g.is_main()) std::fprintf(stderr, "cache-oracle: %s in %.1f s\n", rep.summary().c_str(), rep.seconds);
  if (g.is_main() && rep.failed > 0) print_failed_warning(rep);
}

// One rank's error ends every rank of the job (the others may wait in a collective).
void run_cache_oracle_job(const CacheOracleArgs& a) {
  const dist::ProcessGroup& g = dist::world();
  if (g.size() == 1) return run_cache_oracle(a);
  try {
    run_cache_oracle(a);
  } catch (const std::exception& e) {
    g.abort(e.what());
  }
}

void setup_cache_oracle(CLI::App& root) {
  auto args = std::make_shared<CacheOracleArgs>();
  CLI::App* cmd = root.add_subcommand("cache-oracle", "Compute and cache oracle features (DINOv2 or built-in) of a dataset");
  cmd->add_option("--data", args->data, "Dataset yaml (path, train, val, names)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--oracle", args->oracle, "dinov2-vits14 (training target), dinov2-vits14-eval, or builtin (no weights)")
      ->capture_default_str();
  cmd->add_option("--weights", args->weights,
                  "DINOv2 safetensors (torch-hub or Hugging Face names; see scripts/convert_dinov2.py)");
  add_bounded_option(*cmd, "--imgsz", args->imgsz, "Square letterboxed input size (multiple of 14, 14..2048)", 14,
                     2048);
  cmd->add_option("--out", args->out, "Cache folder (created, or resumed when it exists)")->required();
  cmd->add_option("--splits", args->splits, "Comma-separated splits of the yaml")->capture_default_str();
  add_bounded_option(*cmd, "--batch", args->batch, "Images per oracle forward", 1, kMaxBatch);
  add_bounded_option(*cmd, "--shard-size", args->shard_size, "Images per shard file", 1, kMaxShardImages);
  cmd->add_option("--resize", args->resize,
                  "linear: as the training loader with augmentation; eval: INTER_AREA when shrinking")
      ->capture_default_str();
  cmd->add_flag("--overwrite", args->overwrite, "Replace a cache made with another configuration");
  cmd->add_flag("--allow-outside-root", args->allow_outside_root,
                "Allow data.yaml splits and image-list entries outside the dataset root (path:); refused by default");
  cmd->add_option("--threads", args->threads, "CPU threads (default: all; under mpirun, the cores shared between the ranks of a host)")->check(ThreadCount);
  cmd->callback([args] { run_cache_oracle_job(*args); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(cache_oracle, setup_cache_oracle);

}  // namespace auxft::apps
