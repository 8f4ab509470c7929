// Fuzz target: the .npy reader (core/npy.h, load_npy) over a whole file.
// Every element of an accepted array is read (ASan checks the buffer).
#include "core/npy.h"
#include "fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace auxft;
  const std::string path = fuzz::write_scratch("input.npy", fuzz::as_view(data, size));
  fuzz::accepts([&] {
    const Tensor t = load_npy(path);
    if (t.numel() > static_cast<int64_t>(size)) throw std::logic_error("npy: more elements than input bytes");
    volatile double sum = 0;
    for (double v : t.to_vector()) sum = sum + v;
  });
  return 0;
}
