// Re-runs of the OpenImages importer into a folder it made: --replace, a
// complete re-run, a run killed at every write, and a manifest that cannot be
// trusted.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <nlohmann/json.hpp>
#include <set>

#include "datasets/openimages.h"
#include "datasets/openimages_output.h"
#include "openimages_test_util.h"

namespace auxft::datasets {
namespace {

using data::DataError;
namespace fs = std::filesystem;

using namespace testing;

// The same images, other boxes: image 1 keeps one box, 2 is gone, 3 gains one.
const char* kOtherRows =
    "aaaa000000000001,xclick,/m/mug,1,0.1,0.5,0.2,0.6,0,0,0,0,0\n"
    "aaaa000000000003,xclick,/m/tb,1,0.5,1.0,0.5,1.0,0,0,0,0,0\n";

TEST(OpenImagesReplace, LeavesExactlyAFreshImportAndKeepsForeignFiles) {
  const auto root = fresh_dir();
  const fs::path src = make_oi_tree(root), out = root / "out", fresh = root / "fresh";
  import_openimages(oi_options(src, out));
  write_text(out / "notes.txt", "mine\n");
  write_text(out / "val/images/mine.jpg", "not an import's file");
  write_text(out / "val/labels/mine.txt", "0 0.5 0.5 0.1 0.1\n");
  write_text(src / "validation-annotations-bbox.csv", std::string(kOiHeader) + kOtherRows);
  OpenImagesOptions o = oi_options(src, out);
  o.replace = true;
  const OpenImagesReport r = import_openimages(o);
  EXPECT_EQ(r.output_state, "replaced");
  EXPECT_EQ(r.files_removed, 6);  // 2 images, 2 labels, missing_images.txt, data.yaml
  EXPECT_EQ(read_text(out / "notes.txt"), "mine\n");
  EXPECT_EQ(read_text(out / "val/images/mine.jpg"), "not an import's file");
  EXPECT_EQ(read_text(out / "val/labels/mine.txt"), "0 0.5 0.5 0.1 0.1\n");
  EXPECT_FALSE(fs::exists(out / "val/images/aaaa000000000002.jpg"));
  EXPECT_EQ(read_text(out / "val/labels/aaaa000000000003.txt"), "11 0.75 0.75 0.5 0.5\n");
  import_openimages(oi_options(src, fresh));
  for (const char* own : {"notes.txt", "val/images/mine.jpg", "val/labels/mine.txt"}) fs::remove(out / own);
  EXPECT_EQ(snapshot_neutral(out), snapshot_neutral(fresh));
}

TEST(OpenImagesReplace, CompleteRerunRewritesNothing) {
  const auto root = fresh_dir();
  const fs::path src = make_oi_tree(root), out = root / "out";
  EXPECT_EQ(import_openimages(oi_options(src, out)).output_state, "new");
  std::map<std::string, fs::file_time_type> before;
  for (const auto& e : fs::recursive_directory_iterator(out)) before[e.path().string()] = e.last_write_time();
  const OpenImagesReport r = import_openimages(oi_options(src, out));
  EXPECT_EQ(r.output_state, "resumed");
  EXPECT_EQ(r.files_removed, 0);
  EXPECT_EQ(r.splits[0].labels_written, 0);
  std::map<std::string, fs::file_time_type> after;
  for (const auto& e : fs::recursive_directory_iterator(out)) after[e.path().string()] = e.last_write_time();
  EXPECT_EQ(after, before);
  EXPECT_TRUE(fs::exists(out / kImportManifestName));
}

TEST(OpenImagesReplace, ChangedSplitsAreNamedInTheRefusal) {
  const auto root = fresh_dir();
  const fs::path src = make_oi_tree(root), out = root / "out";
  import_openimages(oi_options(src, out));
  write_text(src / "test-annotations-bbox.csv", std::string(kOiHeader));
  try {
    import_openimages(oi_options(src, out));
    FAIL() << "no refusal";
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("splits val -> val,test"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("delete the 6 files"), std::string::npos) << e.what();
  }
}

// A manifest is only trusted for paths the importer writes: a tampered one
// that lists a file outside the output is refused, and nothing is deleted.
TEST(OpenImagesReplace, TamperedManifestIsRefusedAndNothingIsDeleted) {
  const auto root = fresh_dir();
  const fs::path src = make_oi_tree(root), out = root / "out";
  import_openimages(oi_options(src, out));
  write_text(root / "victim.jpg", "precious");
  write_text(root / "victim.txt", "precious");
  const fs::path manifest = out / kImportManifestName;
  const nlohmann::json good = nlohmann::json::parse(read_text(manifest));
  write_text(src / "validation-annotations-bbox.csv", std::string(kOiHeader) + kOtherRows);  // other inputs
  struct Case {
    const char* why;
    std::function<void(nlohmann::json&)> edit;
  };
  const Case cases[] = {
      {"bad ImageID '../../../victim'", [](nlohmann::json& j) { j["images"]["val"].push_back("../../../victim"); }},
      {"'../victim.txt' is not a file the importer writes", [](nlohmann::json& j) { j["files"].push_back("../victim.txt"); }},
      {"unknown split 'x'", [](nlohmann::json& j) { j["images"]["x"] = {"aaaa000000000001"}; }},
      {"type must be", [](nlohmann::json& j) { j["inputs"]["csvs"][0]["size"] = "big"; }},
      {"key 'src' not found", [](nlohmann::json& j) { j["inputs"].erase("src"); }},
  };
  for (const auto& c : cases) {
    nlohmann::json j = good;
    c.edit(j);
    write_text(manifest, j.dump());
    const auto before = snapshot(out);
    OpenImagesOptions o = oi_options(src, out);
    o.replace = true;
    try {
      import_openimages(o);
      ADD_FAILURE() << "trusted a manifest with " << c.why;
    } catch (const DataError& e) {
      const std::string msg = e.what();
      EXPECT_EQ(msg.rfind(manifest.string() + ": unreadable import manifest", 0), 0u) << msg;
      EXPECT_NE(msg.find(c.why), std::string::npos) << msg;
    }
    EXPECT_EQ(snapshot(out), before) << c.why;
  }
  EXPECT_EQ(read_text(root / "victim.jpg"), "precious");
  EXPECT_EQ(read_text(root / "victim.txt"), "precious");
}

TEST(OpenImagesReplace, OutputPathThatIsAFileIsAnError) {
  const auto root = fresh_dir();
  const fs::path src = make_oi_tree(root);
  write_text(root / "file", "x");
  try {
    import_openimages(oi_options(src, root / "file"));
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("file: the output path exists and is not a folder"), std::string::npos)
        << e.what();
  }
}

// Run by the next test in a child process that SIGKILLs itself at its Nth
// rename (AUXFT_FAULT_KILL_AT_RENAME, util/atomic_file.h).
TEST(OpenImagesReplace, DISABLED_ChildImport) {
  const char* src = std::getenv("AUXFT_OI_CHILD_SRC");
  const char* out = std::getenv("AUXFT_OI_CHILD_OUT");
  ASSERT_TRUE(src && out);
  import_openimages(oi_options(src, out));
}

// Every file in a killed run's output is the manifest, a temp file or listed in the manifest.
void expect_every_file_listed(const fs::path& out) {
  const fs::path manifest = out / kImportManifestName;
  std::set<std::string> listed;
  if (fs::exists(manifest)) {
    const auto j = nlohmann::json::parse(read_text(manifest));
    for (const auto& f : j.at("files")) listed.insert(f.get<std::string>());
    for (const auto& [split, ids] : j.at("images").items())
      for (const auto& id : ids) {
        listed.insert(split + "/images/" + id.get<std::string>() + ".jpg");
        listed.insert(split + "/labels/" + id.get<std::string>() + ".txt");
      }
  }
  for (const auto& e : fs::recursive_directory_iterator(out)) {
    const std::string rel = fs::relative(e.path(), out).string();
    if (e.is_directory() || rel == kImportManifestName || rel.find(".tmp.") != std::string::npos) continue;
    EXPECT_TRUE(listed.count(rel)) << rel << " was written before the manifest listed it";
  }
}

TEST(OpenImagesReplace, RunKilledAtAnyWriteResumesToAFreshImport) {
  const auto root = fresh_dir();
  const fs::path src = make_oi_tree(root), full = root / "full";
  import_openimages(oi_options(src, full));
  const auto want = snapshot_neutral(full);
  ::setenv("AUXFT_OI_CHILD_SRC", src.c_str(), 1);
  int kills = 0;
  for (int n = 1; n < 100; ++n) {
    const fs::path cut = root / numbered("cut", n);
    ::setenv("AUXFT_OI_CHILD_OUT", cut.c_str(), 1);
    const std::string cmd = "AUXFT_FAULT_KILL_AT_RENAME=" + std::to_string(n) + " /proc/" +
                            std::to_string(::getpid()) +
                            "/exe --gtest_also_run_disabled_tests --gtest_filter=OpenImagesReplace.DISABLED_ChildImport"
                            " >/dev/null 2>&1";
    const int status = std::system(cmd.c_str());
    if (status == 0) break;  // n is past the last rename: the child finished
    ++kills;
    SCOPED_TRACE("killed at rename " + std::to_string(n));
    expect_every_file_listed(cut);
    const OpenImagesReport r = import_openimages(oi_options(src, cut));
    EXPECT_EQ(r.output_state, n == 1 ? "new" : "resumed");
    EXPECT_EQ(snapshot_neutral(cut), want);
  }
  EXPECT_GE(kills, 8);  // manifest, images, labels, lists, data.yaml
}

}  // namespace
}  // namespace auxft::datasets
