// The ctest replay of a fuzz target (fuzz/CMakeLists.txt, label fuzz): runs
// its LLVMFuzzerTestOneInput once on every file under the given folders (the
// committed corpus and regressions), as libFuzzer would on a reproducer, but
// built by the normal compiler without libFuzzer. A crash or an escaping
// exception fails the test; a missing folder counts as empty.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size);

namespace {

std::vector<std::filesystem::path> inputs_under(const std::vector<std::string>& roots) {
  std::vector<std::filesystem::path> files;
  for (const std::string& root : roots) {
    if (!std::filesystem::is_directory(root)) continue;
    for (const auto& e : std::filesystem::recursive_directory_iterator(root))
      if (e.is_regular_file()) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());  // a stable order for the log
  return files;
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> roots(argv + 1, argv + argc);
  const auto files = inputs_under(roots);
  if (files.empty()) {
    std::fprintf(stderr, "fuzz replay: no inputs under the given folders\n");
    return 1;  // the corpus is committed: none means a wrong path
  }
  for (const auto& f : files) {
    std::ifstream in(f, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::fprintf(stderr, "replay %s (%zu bytes)\n", f.string().c_str(), bytes.size());
    LLVMFuzzerTestOneInput(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
  }
  std::printf("fuzz replay: %zu inputs, no crash\n", files.size());
  return 0;
}
