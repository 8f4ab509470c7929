// Fuzz target: the oracle-cache shard header decoder
// (oracle/oracle_cache_format.h, decode_header) on in-memory bytes, read as a
// whole shard file. An accepted header must promise no more than the file
// holds (in exact arithmetic, not wrapped 64-bit), and re-encode to itself.
#include <cstring>

#include "fuzz/fuzz_support.h"
#include "oracle/oracle_cache_format.h"

namespace fmt = auxft::oracle::cache_format;

namespace {

void check_accepted(const fmt::ShardHeader& h, size_t size) {
  using u128 = unsigned __int128;
  if (u128{2} * h.C * h.h * h.w != h.entry_bytes)
    throw std::logic_error("shard header: entry_bytes accepted though it is not C*h*w*2");
  if (u128{h.data_offset} + u128{h.entry_bytes} * h.count > size)
    throw std::logic_error("shard header: accepted entries that extend beyond the file");
  if (h.records.size() != h.count) throw std::logic_error("shard header: record count differs from count");
  const std::string again = fmt::encode_header(h);
  fmt::ShardHeader h2;
  if (again.size() != h.data_offset) throw std::logic_error("shard header: re-encoded size differs");
  std::string file = again;
  file.resize(size, '\0');
  if (!fmt::decode_header(reinterpret_cast<const uint8_t*>(file.data()), file.size(), file.size(), h2).empty() ||
      h2.count != h.count || h2.C != h.C || std::memcmp(h2.fingerprint, h.fingerprint, 8) != 0)
    throw std::logic_error("shard header: re-encoded header does not decode to itself");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  fmt::ShardHeader h;
  if (fmt::decode_header(data, size, size, h).empty()) check_accepted(h, size);
  // As the writer's check reads it: only the first 4 KiB in memory, the file longer.
  fmt::ShardHeader partial;
  const size_t head = size < 4096 ? size : 4096;
  fmt::decode_header(data, head, uint64_t{size} * 4, partial);
  return 0;
}
