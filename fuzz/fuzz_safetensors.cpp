// Fuzz target: the safetensors reader (nn/safetensors.h) over a whole file:
// [u64 header length][JSON header][data]. Accepted files must hold tensors
// whose sizes agree with their shapes.
#include "fuzz/fuzz_support.h"
#include "nn/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace auxft;
  const std::string path = fuzz::write_scratch("input.safetensors", fuzz::as_view(data, size));
  fuzz::accepts([&] {
    const nn::SafetensorsFile f = nn::read_safetensors(path);
    for (const auto& [name, t] : f.tensors) {
      int64_t n = 1;
      for (int64_t d : t.shape()) n *= d;
      if (n != t.numel()) throw std::logic_error("safetensors: " + name + ": numel disagrees with its shape");
    }
  });
  return 0;
}
