// Fuzz target: the personalization store (personalize/store.h,
// PrototypeStore::load) over a whole JSON file. An accepted store must obey
// the bounds load() promises and survive save + load unchanged.
#include "fuzz/fuzz_support.h"
#include "personalize/store.h"

namespace ps = auxft::personalize;

namespace {

void check_accepted(const ps::PrototypeStore& s) {
  for (const auto& in : s.instances) {
    if (in.fine < 0 || in.fine >= ps::PrototypeStore::kMaxFine) throw std::logic_error("store: fine id out of range");
    if (in.count < 1 || in.count > ps::PrototypeStore::kMaxCount) throw std::logic_error("store: count out of range");
    if (static_cast<int64_t>(in.mean.size()) != s.dim) throw std::logic_error("store: mean of the wrong dim");
  }
  (void)s.prototypes(true);
  const std::string again = auxft::fuzz::scratch_dir() + "/again.json";
  s.save(again);
  const ps::PrototypeStore s2 = ps::PrototypeStore::load(again);
  if (s2.instances.size() != s.instances.size() || s2.dim != s.dim) throw std::logic_error("store: save/load changed it");
  for (size_t i = 0; i < s.instances.size(); ++i)
    if (s2.instances[i].name != s.instances[i].name || s2.instances[i].mean != s.instances[i].mean ||
        s2.instances[i].fine != s.instances[i].fine || s2.instances[i].count != s.instances[i].count)
      throw std::logic_error("store: save/load changed instance " + s.instances[i].name);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace auxft;
  const std::string path = fuzz::write_scratch("store.json", fuzz::as_view(data, size));
  fuzz::accepts([&] { check_accepted(ps::PrototypeStore::load(path)); });
  return 0;
}
