// safetensors I/O: round trips, half-precision reading, every error path,
// and strict / partial loading of a model's state dict.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <map>
#include <string>

#include "core/random.h"
#include "nn/safetensors.h"
#include "nn/yolo/yolov8.h"
#include "tests/support/temp_dirs.h"

namespace auxft::nn {
namespace {

std::string tmp_path(const std::string& name) {
  return (auxft::testing::process_temp_dir("auxft_safetensors") / ("st_" + name + ".safetensors")).string();
}

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}
void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}
// A raw file: header JSON (length-prefixed) + data bytes.
std::string make_file(const std::string& header, const std::string& data) {
  std::string out(8, '\0');
  uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) out[i] = static_cast<char>((n >> (8 * i)) & 0xff);
  return out + header + data;
}

// Expects read_safetensors(path) to throw a message containing the path and every needle.
void expect_read_error(const std::string& path, const std::vector<std::string>& needles) {
  try {
    read_safetensors(path);
    ADD_FAILURE() << "no exception for " << path;
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    for (const auto& n : needles) EXPECT_NE(msg.find(n), std::string::npos) << "'" << n << "' not in: " << msg;
  }
}

TEST(Safetensors, round_trip_f32_f64_i64_and_metadata) {
  Generator gen(3);
  NamedTensors ts = {{"b.weight", Tensor::randn({3, 4, 2}, gen)},
                     {"a.scalar", Tensor::scalar(2.5, DType::f64)},
                     {"count", Tensor::from_indices({7, -3}, {2})},
                     {"empty", Tensor::zeros({0, 5})}};
  const std::string path = tmp_path("roundtrip");
  write_safetensors(path, ts, {{"auxft.model", "yolov8n"}, {"note", "x\"y"}});
  // The header is padded to 8 bytes, and the data follows it.
  const std::string bytes = read_bytes(path);
  uint64_t hl = 0;
  std::memcpy(&hl, bytes.data(), 8);
  EXPECT_EQ(hl % 8, 0u);
  EXPECT_EQ(bytes.size(), 8 + hl + (24 * 4 + 8 + 16));

  SafetensorsFile f = read_safetensors(path, DType::f32);
  ASSERT_EQ(f.tensors.size(), 4u);
  // File order = write order (data offsets ascending).
  EXPECT_EQ(f.tensors[0].first, "b.weight");
  EXPECT_EQ(f.tensors[1].first, "a.scalar");
  EXPECT_EQ(f.tensors[0].second.to_vector(), ts[0].second.to_vector());
  EXPECT_EQ(f.tensors[1].second.dtype(), DType::f32);  // converted on request
  EXPECT_EQ(f.tensors[1].second.shape(), Shape{});
  EXPECT_EQ(f.tensors[1].second.item(), 2.5);
  EXPECT_EQ(f.tensors[2].second.dtype(), DType::i64);
  EXPECT_EQ(f.tensors[2].second.to_vector(), (std::vector<double>{7, -3}));
  EXPECT_EQ(f.tensors[3].second.shape(), (Shape{0, 5}));
  EXPECT_EQ(f.metadata.at("auxft.model"), "yolov8n");
  EXPECT_EQ(f.metadata.at("note"), "x\"y");
  ASSERT_NE(f.find("count"), nullptr);
  EXPECT_EQ(f.find("nope"), nullptr);
  // f64 stays exact when read as f64.
  SafetensorsFile d = read_safetensors(path, DType::f64);
  EXPECT_EQ(d.tensors[0].second.dtype(), DType::f64);
  EXPECT_EQ(d.tensors[0].second.to_vector(), ts[0].second.to_vector());
  // No temporary file is left behind.
  EXPECT_FALSE(std::ifstream(path + ".tmp." + std::to_string(::getpid())).good());
}

TEST(Safetensors, reads_f16_and_bf16) {
  // F16: 1, -2, 0.5, 65504 (max), 2^-24 (smallest subnormal), +inf.
  const uint16_t h[] = {0x3c00, 0xc000, 0x3800, 0x7bff, 0x0001, 0x7c00};
  // BF16: 1, -3.5, 0.15625.
  const uint16_t b[] = {0x3f80, 0xc060, 0x3e20};
  std::string data(reinterpret_cast<const char*>(h), sizeof h);
  data += std::string(reinterpret_cast<const char*>(b), sizeof b);
  const std::string header =
      R"({"h":{"dtype":"F16","shape":[2,3],"data_offsets":[0,12]},"b":{"dtype":"BF16","shape":[3],"data_offsets":[12,18]}})";
  const std::string path = tmp_path("half");
  write_bytes(path, make_file(header, data));
  SafetensorsFile f = read_safetensors(path);
  const std::vector<double> hv = f.find("h")->to_vector();
  EXPECT_EQ(hv[0], 1.0);
  EXPECT_EQ(hv[1], -2.0);
  EXPECT_EQ(hv[2], 0.5);
  EXPECT_EQ(hv[3], 65504.0);
  EXPECT_EQ(hv[4], std::ldexp(1.0, -24));
  EXPECT_TRUE(std::isinf(hv[5]) && hv[5] > 0);
  EXPECT_EQ(f.find("b")->to_vector(), (std::vector<double>{1.0, -3.5, 0.15625}));
  EXPECT_EQ(f.find("h")->shape(), (Shape{2, 3}));
}

TEST(Safetensors, error_truncated_and_short_files) {
  const std::string path = tmp_path("trunc");
  write_safetensors(path, {{"w", Tensor::ones({16})}, {"v", Tensor::ones({8})}});
  const std::string bytes = read_bytes(path);
  // Cut into the data: the last tensor's offsets point past the end.
  write_bytes(path, bytes.substr(0, bytes.size() - 5));
  expect_read_error(path, {"tensor 'v'", "out of range", "truncated"});
  // Cut into the header.
  write_bytes(path, bytes.substr(0, 20));
  expect_read_error(path, {"header length", "exceeds the file size"});
  // Shorter than the length prefix.
  write_bytes(path, bytes.substr(0, 5));
  expect_read_error(path, {"truncated file", "5 bytes"});
  expect_read_error(tmp_path("does_not_exist"), {"cannot open"});
}

TEST(Safetensors, error_corrupt_header) {
  const std::string path = tmp_path("corrupt");
  write_bytes(path, make_file("{\"w\": {\"dtype\": \"F32\", \"shape\": [1], \"data_off", std::string(4, '\0')));
  expect_read_error(path, {"malformed JSON"});
  write_bytes(path, make_file("[1, 2, 3]", ""));
  expect_read_error(path, {"not an object"});
  write_bytes(path, make_file(R"({"w":{"dtype":"F32","shape":[1]}})", std::string(4, '\0')));
  expect_read_error(path, {"tensor 'w'", "data_offsets"});
  write_bytes(path, make_file(R"({"w":{"dtype":"F32","shape":[-1],"data_offsets":[0,4]}})", std::string(4, '\0')));
  expect_read_error(path, {"tensor 'w'", "non-negative"});
  write_bytes(path, make_file(R"({"__metadata__":{"k":3}})", ""));
  expect_read_error(path, {"__metadata__", "'k'"});
  // An absurd header length (a random file).
  std::string junk(64, '\x7f');
  write_bytes(path, junk);
  expect_read_error(path, {"header length"});
}

TEST(Safetensors, error_unknown_dtype) {
  const std::string path = tmp_path("dtype");
  write_bytes(path, make_file(R"({"q":{"dtype":"Q4","shape":[2],"data_offsets":[0,2]}})", std::string(2, '\0')));
  expect_read_error(path, {"tensor 'q'", "dtype 'Q4'"});
  write_bytes(path, make_file(R"({"q":{"dtype":"I32","shape":[2],"data_offsets":[0,8]}})", std::string(8, '\0')));
  expect_read_error(path, {"tensor 'q'", "dtype 'I32'"});
}

TEST(Safetensors, error_offsets) {
  const std::string path = tmp_path("offsets");
  const std::string data(16, '\0');
  write_bytes(path, make_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},"b":{"dtype":"F32","shape":[2],"data_offsets":[4,12]}})", data));
  expect_read_error(path, {"'a'", "'b'", "overlapping"});
  write_bytes(path, make_file(R"({"a":{"dtype":"F32","shape":[2],"data_offsets":[8,24]}})", data));
  expect_read_error(path, {"tensor 'a'", "out of range"});
  write_bytes(path, make_file(R"({"a":{"dtype":"F32","shape":[3],"data_offsets":[0,8]}})", data));
  expect_read_error(path, {"tensor 'a'", "shape [3]", "expected 12"});
  write_bytes(path, make_file(R"({"a":{"dtype":"F32","shape":[0],"data_offsets":[8,4]}})", data));
  expect_read_error(path, {"tensor 'a'", "reversed"});
}

TEST(Safetensors, model_round_trip_is_exact) {
  YoloV8 a({'n', 31, 11, true}), b({'n', 31, 12, true});
  const std::string path = tmp_path("model");
  save_weights(a, path, {{"auxft.model", a.arch()}});
  const auto meta = load_weights(b, path);
  EXPECT_EQ(meta.at("auxft.model"), "yolov8n");
  const NamedTensors sa = a.state_dict(), sb = b.state_dict();
  ASSERT_EQ(sa.size(), sb.size());
  for (size_t i = 0; i < sa.size(); ++i) {
    EXPECT_EQ(sa[i].first, sb[i].first);
    EXPECT_EQ(sa[i].second.to_vector(), sb[i].second.to_vector()) << sa[i].first;
  }
}

TEST(Safetensors, strict_load_names_the_wrong_shaped_tensor) {
  YoloV8 m({'n', 80, 1, true});
  NamedTensors sd = m.state_dict();
  for (auto& [n, t] : sd)
    if (n == "model.22.cv3.1.2.weight") t = Tensor::zeros({81, 80, 1, 1});
  const std::string path = tmp_path("bad_shape");
  write_safetensors(path, sd);
  YoloV8 target({'n', 80, 2, true});
  const std::vector<double> before = target.state_dict()[0].second.to_vector();
  try {
    load_weights(target, path);
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("model.22.cv3.1.2.weight expected [80, 80, 1, 1] found [81, 80, 1, 1]"), std::string::npos)
        << msg;
    EXPECT_NE(msg.find("1 wrong shape"), std::string::npos) << msg;
  }
  // Strict failure copies nothing.
  EXPECT_EQ(target.state_dict()[0].second.to_vector(), before);
}

TEST(Safetensors, strict_load_lists_missing_and_unexpected) {
  YoloV8 m({'n', 80, 1, true});
  NamedTensors sd = m.state_dict();
  sd.erase(sd.begin() + 4);  // model.0.bn.running_var
  sd.emplace_back("model.23.extra", Tensor::zeros({2}));
  YoloV8 target({'n', 80, 2, true});
  try {
    target.load_state_dict(sd, LoadMode::strict, "file.safetensors");
    FAIL() << "no exception";
  } catch (const std::runtime_error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("file.safetensors"), std::string::npos) << msg;
    EXPECT_NE(msg.find("missing: model.0.bn.running_var"), std::string::npos) << msg;
    EXPECT_NE(msg.find("unexpected: model.23.extra"), std::string::npos) << msg;
  }
}

TEST(Safetensors, partial_load_for_a_new_class_count) {
  // COCO-shaped (nc = 80) weights into a 31-class model: all of cv3 except the
  // num_batches_tracked entries mismatches, "Transferred 319/355" (spec 2.2).
  YoloV8 coco({'n', 80, 1, true}), mine({'n', 31, 2, true});
  const std::string path = tmp_path("partial");
  save_weights(coco, path);
  LoadReport rep;
  load_weights(mine, path, LoadMode::partial, &rep);
  EXPECT_EQ(rep.loaded.size(), 319u);
  EXPECT_EQ(rep.model_entries, 355);
  EXPECT_EQ(rep.mismatched.size(), 36u);
  EXPECT_TRUE(rep.missing.empty());
  EXPECT_TRUE(rep.unexpected.empty());
  EXPECT_NE(rep.summary().find("Transferred 319/355 items"), std::string::npos);
  // Matching tensors were copied, mismatched ones kept.
  std::map<std::string, Tensor> a, b;
  for (auto& [n, t] : coco.state_dict()) a[n] = t;
  for (auto& [n, t] : mine.state_dict()) b[n] = t;
  EXPECT_EQ(a["model.21.cv2.conv.weight"].to_vector(), b["model.21.cv2.conv.weight"].to_vector());
  EXPECT_EQ(b["model.22.cv3.0.2.weight"].shape(), (Shape{31, 64, 1, 1}));
}

}  // namespace
}  // namespace auxft::nn
