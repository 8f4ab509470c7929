// Fuzz target: the `.pt` reader. An input starting with a ZIP local header
// ("PK\3\4") is a whole checkpoint file (nn/torch_zip.h + nn/torch_pickle.h
// through nn/torch_checkpoint.h, tensors read from their storages); anything
// else is a bare pickle stream for nn::unpickle.
#include "fuzz/fuzz_support.h"
#include "nn/torch_checkpoint.h"

namespace {

// Visits what the unpickler built (bounded: a hostile pickle may share or
// nest values deeply), so dangling pointers in the arena show up under ASan.
void walk(const auxft::nn::PyValue* v, int depth, size_t& budget) {
  if (!v || depth > 64 || budget == 0) return;
  --budget;
  (void)v->describe();
  for (const auto* item : v->items) walk(item, depth + 1, budget);
  for (const auto& [k, val] : v->entries) {
    walk(k, depth + 1, budget);
    walk(val, depth + 1, budget);
  }
  walk(v->cls, depth + 1, budget);
  walk(v->state, depth + 1, budget);
  walk(v->storage, depth + 1, budget);
}

void read_checkpoint(const std::string& path) {
  using auxft::nn::TorchCheckpoint;
  const TorchCheckpoint ckpt(path);
  const auto& root = ckpt.root();
  size_t budget = 100000;
  walk(&root, 0, budget);
  if (TorchCheckpoint::is_module(root) || TorchCheckpoint::is_tensor_dict(root)) {
    for (const auto& [name, t] : ckpt.state_dict(root, "root")) {
      volatile double sum = 0;
      for (double x : t.to_vector()) sum = sum + x;
    }
  } else if (const auto* model = root.get("model")) {
    if (TorchCheckpoint::is_module(*model)) (void)ckpt.state_dict(*model, "model");
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace auxft;
  const std::string_view bytes = fuzz::as_view(data, size);
  if (nn::TorchZip::looks_like_zip(bytes)) {
    const std::string path = fuzz::write_scratch("input.pt", bytes);
    fuzz::accepts([&] { read_checkpoint(path); });
  } else {
    fuzz::accepts([&] {
      const nn::Pickle p = nn::unpickle(bytes, "fuzz.pkl");
      size_t budget = 100000;
      walk(p.root, 0, budget);
    });
  }
  return 0;
}
