// Fuzz target: the data.yaml reader (data/yolo_dataset.h, DataYaml::load:
// path, splits, names, coarse/fine names, idmap) and the names-file reader
// (data/names.h). An accepted idmap must map into the ranges load() promises.
#include "data/names.h"
#include "data/yolo_dataset.h"
#include "fuzz/fuzz_support.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace auxft;
  const std::string path = fuzz::write_scratch("data.yaml", fuzz::as_view(data, size));
  fuzz::accepts([&] {
    const data::DataYaml d = data::DataYaml::load(path);
    const std::vector<int> dense = d.idmap_vector();
    if (dense.size() != d.fine_class_count()) throw std::logic_error("data.yaml: idmap_vector size");
    for (int c : dense)
      if (c < -1 || (!d.coarse_names.empty() && c >= static_cast<int>(d.coarse_names.size())))
        throw std::logic_error("data.yaml: accepted an idmap value out of range");
    for (const char* s : {"train", "val", "test"})
      if (d.has_split(s)) (void)d.split(s);
    (void)d.valid_coarse();
  });
  fuzz::accepts([&] { (void)data::read_names_yaml(path); });
  return 0;
}
