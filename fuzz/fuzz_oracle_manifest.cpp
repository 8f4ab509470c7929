// Fuzz target: opening an oracle cache (oracle/oracle_cache.h,
// OracleCache::open): the input is manifest.json, optionally followed by a
// NUL byte and the bytes of shard-00000.bin. An opened cache is queried as
// the training loader does (get of its first entries, stale()).
#include <filesystem>

#include "fuzz/fuzz_support.h"
#include "oracle/oracle_cache.h"

namespace fs = std::filesystem;

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace auxft;
  const std::string_view bytes = fuzz::as_view(data, size);
  const size_t nul = bytes.find('\0');
  const fs::path dir = fs::path(fuzz::scratch_dir()) / "cache";
  fs::remove_all(dir);
  fs::create_directories(dir);
  fuzz::write_scratch("cache/manifest.json", bytes.substr(0, nul));
  if (nul != std::string_view::npos) fuzz::write_scratch("cache/shard-00000.bin", bytes.substr(nul + 1));
  fuzz::accepts([&] {
    const oracle::OracleCache cache = oracle::OracleCache::open(dir.string(), fuzz::scratch_dir());
    (void)cache.stale();
    for (const std::string name : {"images/train/a.png", "a.jpg"}) {
      const std::string image = fuzz::scratch_dir() + "/" + name;
      if (!cache.contains(image)) continue;
      fuzz::accepts([&] {
        const Tensor t = cache.get(image, true, false);
        if (t.numel() != cache.channels() * cache.grid_h() * cache.grid_w())
          throw std::logic_error("oracle cache: entry of the wrong size");
      });
    }
  });
  return 0;
}
