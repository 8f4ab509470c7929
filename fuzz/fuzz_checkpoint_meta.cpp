// Fuzz target: checkpoint metadata (nn/checkpoint_meta.h). The input is a
// metadata map, one "key=value" per line (a value may hold '='), fed to
// CheckpointMeta::from_map and from_file (against a file without tensors),
// and each value to parse_names_json. An accepted map must round-trip:
// to_map() of the result parses back to the same kind, nc and names.
#include <sstream>

#include "fuzz/fuzz_support.h"
#include "nn/checkpoint_meta.h"

namespace {

auxft::nn::MetadataMap parse_map(std::string_view bytes) {
  auxft::nn::MetadataMap m;
  std::istringstream lines{std::string(bytes)};
  for (std::string line; std::getline(lines, line);) {
    const size_t eq = line.find('=');
    if (eq == std::string::npos) continue;
    m[line.substr(0, eq)] = line.substr(eq + 1);
  }
  return m;
}

void check_round_trip(const auxft::nn::CheckpointMeta& meta) {
  using auxft::nn::CheckpointMeta;
  const CheckpointMeta again = CheckpointMeta::from_map(meta.to_map(), "<round trip>");
  if (again.kind != meta.kind || again.nc != meta.nc || again.names != meta.names || again.imgsz != meta.imgsz)
    throw std::logic_error("checkpoint meta: to_map() does not read back to the same metadata");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace auxft;
  const nn::MetadataMap m = parse_map(fuzz::as_view(data, size));
  fuzz::accepts([&] {
    const nn::CheckpointMeta meta = nn::CheckpointMeta::from_map(m, "fuzz.safetensors");
    if (meta.nc > 0 && static_cast<int64_t>(meta.names.size()) > meta.nc)
      throw std::logic_error("checkpoint meta: more names than nc accepted");
    if (meta.kind != nn::CheckpointKind::weights || meta.version > 0) check_round_trip(meta);
  });
  fuzz::accepts([&] {
    nn::SafetensorsFile f;
    f.metadata = m;
    (void)nn::CheckpointMeta::from_file(f, "fuzz.safetensors");
  });
  for (const auto& kv : m) fuzz::accepts([&] { (void)nn::parse_names_json(kv.second); });
  return 0;
}
