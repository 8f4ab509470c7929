// Fuzz target: the OpenImages import's CSV side (datasets/csv.h and the box
// rows of datasets/openimages.h). The input is an annotation CSV, optionally
// followed by a NUL byte and a class-descriptions CSV (else a fixed one naming
// classes of the AuXFT remap table). It goes through the CsvReader alone, then
// through import_openimages (validation split, no images on disk: every kept
// box's image is "missing", so the rows are parsed but nothing is copied).
#include <filesystem>

#include "datasets/csv.h"
#include "datasets/openimages.h"
#include "fuzz/fuzz_support.h"

namespace fs = std::filesystem;

namespace {

constexpr const char* kClasses = "LabelName,DisplayName\n/m/bottle,Bottle\n/m/mug,Mug\n/m/fruit,Fruit\n";

void read_all(const std::string& path) {
  auxft::datasets::CsvReader csv(path);
  std::vector<std::string> fields;
  int64_t last_line = 0;
  while (csv.next(fields)) {
    if (csv.line() <= last_line) throw std::logic_error("csv: record line numbers do not increase");
    last_line = csv.line();
  }
  // +1: a missing final newline is counted as if present (datasets/csv.cpp, csv_remap_test).
  if (csv.bytes_read() > csv.file_size() + 1) throw std::logic_error("csv: read more bytes than the file holds");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace auxft;
  const std::string_view bytes = fuzz::as_view(data, size);
  const size_t nul = bytes.find('\0');
  const fs::path src = fs::path(fuzz::scratch_dir()) / "oi_src";
  const fs::path out = fs::path(fuzz::scratch_dir()) / "oi_out";
  fs::remove_all(out);
  fs::create_directories(src);
  const std::string annotations = fuzz::write_scratch("oi_src/validation-annotations-bbox.csv", bytes.substr(0, nul));
  const std::string classes = fuzz::write_scratch(
      "oi_src/class-descriptions.csv", nul == std::string_view::npos ? std::string_view(kClasses) : bytes.substr(nul + 1));
  fuzz::accepts([&] { read_all(annotations); });
  fuzz::accepts([&] { (void)datasets::read_class_descriptions(classes); });
  for (bool lenient : {false, true}) {
    datasets::OpenImagesOptions opt;
    opt.src = src.string();
    opt.out = out.string();
    opt.splits = {"validation"};
    opt.splits_given = true;
    opt.remap = AUXFT_FUZZ_TABLES_DIR "/openimages_auxft31.csv";
    opt.lenient = lenient;
    opt.max_warnings = 0;
    opt.quiet = true;
    opt.replace = true;
    fuzz::accepts([&] { (void)datasets::import_openimages(opt); });
  }
  return 0;
}
