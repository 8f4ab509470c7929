// The start-of-run checks of data-parallel training (train/ddp_config.h):
// the global batch's split and the per-rank configuration comparison.
#include "train/ddp_config.h"

#include <gtest/gtest.h>

#include <stdexcept>

#include "tests/support/error_message.h"

namespace auxft::train {
namespace {

ConfigDigest digest(const std::string& data_sha, const std::string& images = "8 images") {
  return {{"options", "aa11"}, {"data.yaml", data_sha}, {"train split", images}, {"binary", "bb22"}};
}

TEST(DdpConfig, IdenticalRanksPass) {
  EXPECT_EQ(compare_digests({digest("c0ffee00aa11"), digest("c0ffee00aa11"), digest("c0ffee00aa11")}), "");
}

TEST(DdpConfig, ADifferentDataYamlNamesTheRankAndTheItem) {
  const std::string m = compare_digests({digest("c0ffee00aa11ff"), digest("c0ffee00aa11ff"), digest("deadbeef0001ff")});
  EXPECT_EQ(m, "rank 2 runs a different data.yaml (sha256 deadbeef0001... vs rank 0's c0ffee00aa11...): every rank "
               "must see the same dataset (same files on a shared filesystem)");
}

TEST(DdpConfig, ADifferentSplitAndBinaryAreNamed) {
  EXPECT_EQ(compare_digests({digest("x"), digest("x", "7 images")}),
            "rank 1 runs a different train split (7 images vs rank 0's 8 images): every rank must see the same "
            "dataset (same files on a shared filesystem)");
  ConfigDigest other = digest("x");
  other[3].second = "ffff";
  EXPECT_NE(compare_digests({digest("x"), other}).find("rank 1 runs a different binary"), std::string::npos);
}

TEST(DdpConfig, DigestsSurviveTheirEncoding) {
  const ConfigDigest d = digest("0123");
  EXPECT_EQ(decode_digest(encode_digest(d)), d);
}

TEST(DdpConfig, TheGlobalBatchMustSplitEvenly) {
  EXPECT_NO_THROW(check_global_batch(3, 1));
  EXPECT_NO_THROW(check_global_batch(8, 4));
  EXPECT_EQ(testing::error_message<std::invalid_argument>([] { check_global_batch(2, 4); }),
            "train: --batch 2 (the global batch) is smaller than the 4 ranks: every rank needs at least one image "
            "per batch");
  EXPECT_EQ(testing::error_message<std::invalid_argument>([] { check_global_batch(6, 4); }),
            "train: --batch 6 (the global batch) does not split evenly over 4 ranks: use a multiple of 4");
}

}  // namespace
}  // namespace auxft::train
