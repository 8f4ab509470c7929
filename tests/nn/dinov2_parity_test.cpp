// DINOv2 ViT-S/14 forward against an independent PyTorch model written from
// shared/spec/dinov2.md (tests/nn/ref/dinov2_ref.py), on seeded random
// weights stored as safetensors with the torch-hub and the Hugging Face names.
//
// Error measure: rel = max |ours - ref| / max |ref| over the whole output
// (the outputs have no natural scale per element; near-zero entries would
// make an elementwise ratio meaningless). Float32 must reach 1e-4 at 224 and
// 672 input; float64 at 224 must reach 1e-10 (the maths, without rounding).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

#include "core/npy.h"
#include "nn/dinov2.h"
#include "oracle/oracle.h"
#include "nn/safetensors.h"
#include "util/sha256.h"

namespace auxft::nn {
namespace {

namespace fs = std::filesystem;
using util::sha256_file;
using util::sha256_hex;

// The reference outputs, made once per content of the script (the 672 forward
// in PyTorch takes a while on 2 cores) under the test temp dir.
const std::string& ref_dir() {
  static const std::string dir = [] {
    const std::string script = std::string(AUXFT_SOURCE_DIR) + "/tests/nn/ref/dinov2_ref.py";
    std::ifstream in(script, std::ios::binary);
    std::stringstream ss;
    ss << in.rdbuf();
    const std::string text = ss.str();
    const std::string d = ::testing::TempDir() + "/dinov2_ref_" + sha256_hex(text.data(), text.size()).substr(0, 16);
    if (!fs::exists(d + "/done")) {
      // Made under a private name and renamed into place: ctest may run
      // several of these tests at once, and a half-written folder is never used.
      const std::string tmp = d + ".tmp." + std::to_string(::getpid());
      const std::string cmd = std::string(AUXFT_PYTHON) + " " + script + " " + tmp;
      if (std::system(cmd.c_str()) != 0) throw std::runtime_error("reference script failed: " + cmd);
      std::ofstream(tmp + "/done") << "ok\n";
      std::error_code ec;
      fs::rename(tmp, d, ec);
      if (ec) fs::remove_all(tmp);  // another process got there first
    }
    return d;
  }();
  return dir;
}

Tensor ref(const std::string& name) { return load_npy(ref_dir() + "/" + name + ".npy"); }

double rel_error(const Tensor& ours, const Tensor& expected) {
  EXPECT_EQ(ours.shape(), expected.shape());
  if (ours.shape() != expected.shape()) return INFINITY;
  const std::vector<double> a = ours.to_vector(), b = expected.to_vector();
  double num = 0, den = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    num = std::max(num, std::abs(a[i] - b[i]));
    den = std::max(den, std::abs(b[i]));
  }
  return num / den;
}

#define EXPECT_REL(ours, expected, tol, label)                              \
  do {                                                                      \
    const double rel_ = rel_error(ours, expected);                          \
    std::printf("  %-34s rel err %.3e (tol %.0e)\n", label, rel_, tol);     \
    EXPECT_LE(rel_, tol) << label;                                          \
  } while (0)

std::shared_ptr<DinoV2> load_hub() {
  auto m = std::make_shared<DinoV2>();
  EXPECT_EQ(load_dinov2_weights(*m, ref_dir() + "/dinov2_hub.safetensors"), DinoWeightNames::torch_hub);
  return m;
}

TEST(DinoV2Parity, ParameterCountMatchesSpec) {
  DinoV2 m;
  EXPECT_EQ(m.num_parameters(), 22056576);  // dinov2.md §6
  EXPECT_EQ(m.state_dict().size(), 175u);
  EXPECT_EQ(m.state_dict()[0].first, "cls_token");
  EXPECT_EQ(m.state_dict()[5].first, "blocks.0.norm1.weight");
}

TEST(DinoV2Parity, PositionalEmbedding) {
  auto m = load_hub();
  EXPECT_REL(m->positional_embedding(16, 16), ref("pos_224"), 1e-6, "pos_embed 37->16");
  EXPECT_REL(m->positional_embedding(48, 48), ref("pos_672"), 1e-6, "pos_embed 37->48 (scale 48.1/37)");
  // 37x37 (518 input) uses the table unchanged.
  EXPECT_EQ(m->positional_embedding(37, 37).to_vector(), reshape(m->pos_embed, {1370, 384}).to_vector());
}

TEST(DinoV2Parity, Forward224Float32) {
  auto m = load_hub();
  const auto t0 = std::chrono::steady_clock::now();
  const DinoV2Features f = m->forward_features(ref("xn_224"));
  std::printf("  224 x 2 forward: %.2f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  EXPECT_REL(f.prenorm, ref("prenorm_224"), 1e-4, "x_prenorm patch tokens 224");
  EXPECT_REL(f.norm, ref("norm_224"), 1e-4, "x_norm_patchtokens 224");
  EXPECT_REL(f.prenorm_cls, ref("prenorm_cls_224"), 1e-4, "x_prenorm cls 224");
  EXPECT_REL(f.norm_cls, ref("norm_cls_224"), 1e-4, "x_norm_clstoken 224");
}

TEST(DinoV2Parity, Forward224Float64) {
  auto m = load_hub();
  m->to(DType::f64);
  const DinoV2Features f = m->forward_features(ref("xn_224").to(DType::f64));
  EXPECT_REL(f.prenorm, ref("prenorm_224"), 1e-10, "f64 x_prenorm 224");
  EXPECT_REL(f.norm, ref("norm_224"), 1e-10, "f64 x_norm 224");
  // The fused attention and the one composed from ops agree to rounding.
  m->fused_attention = false;
  const DinoV2Features g = m->forward_features(ref("xn_224").to(DType::f64));
  EXPECT_REL(g.prenorm, f.prenorm, 1e-12, "f64 composed vs fused attention");
}

TEST(DinoV2Parity, HuggingFaceNamesGiveTheSameModel) {
  auto hub = load_hub();
  DinoV2 hf;
  EXPECT_EQ(load_dinov2_weights(hf, ref_dir() + "/dinov2_hf.safetensors"), DinoWeightNames::hugging_face);
  const NamedTensors a = hub->state_dict(), b = hf.state_dict();
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].first, b[i].first);
    EXPECT_EQ(a[i].second.to_vector(), b[i].second.to_vector()) << a[i].first;  // bitwise
  }
}

TEST(DinoV2Parity, Forward672ViaOracle) {
  // The training-target oracle: ImageNet normalisation of x/255, x_prenorm.
  auto oracle = oracle::make_oracle("dinov2-vits14", ref_dir() + "/dinov2_hub.safetensors");
  EXPECT_EQ(oracle->info().channels, 384);
  EXPECT_EQ(oracle->info().normalisation, "imagenet");
  EXPECT_EQ(oracle->info().weights_hash, "sha256:" + sha256_file(ref_dir() + "/dinov2_hub.safetensors"));
  const auto t0 = std::chrono::steady_clock::now();
  const Tensor o = oracle->compute(ref("x01_672"));
  std::printf("  672 x 1 oracle forward: %.2f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  EXPECT_EQ(o.shape(), (Shape{1, 384, 48, 48}));
  EXPECT_REL(o, ref("prenorm_672"), 1e-4, "x_prenorm patch tokens 672");
}

TEST(DinoV2Parity, Forward672NormTokens) {
  auto m = load_hub();
  const DinoV2Features f = m->forward_features(ref("xn_672"));
  EXPECT_REL(f.norm, ref("norm_672"), 1e-4, "x_norm_patchtokens 672");
  EXPECT_REL(f.norm_cls, ref("norm_cls_672"), 1e-4, "x_norm_clstoken 672");
}

TEST(ShapeErrors, dinov2_input_not_multiple_of_patch) {
  DinoV2 m;
  try {
    m.forward_features(Tensor::zeros({1, 3, 30, 28}));
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("dinov2"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("[1, 3, 30, 28]"), std::string::npos) << e.what();
  }
  EXPECT_THROW(m.forward_features(Tensor::zeros({1, 1, 28, 28})), std::invalid_argument);
}

TEST(DinoV2Weights, MissingEntryIsNamed) {
  NamedTensors sd = DinoV2().state_dict();
  sd.erase(sd.begin() + 10);  // a block-0 tensor
  const std::string missing = DinoV2().state_dict()[10].first;
  DinoV2 m;
  try {
    m.load_state_dict(dinov2_to_hub_names(sd), LoadMode::strict, "test", false);
    FAIL() << "no throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
  }
}

TEST(DinoV2Weights, IncompleteHuggingFaceQkvIsNamed) {
  NamedTensors sd = {{"embeddings.cls_token", Tensor::zeros({1, 1, 384})},
                     {"encoder.layer.0.attention.attention.query.weight", Tensor::zeros({384, 384})},
                     {"encoder.layer.0.attention.attention.key.weight", Tensor::zeros({384, 384})}};
  try {
    dinov2_to_hub_names(sd);
    FAIL() << "no throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("encoder.layer.0.attention.attention.value.weight"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace auxft::nn
