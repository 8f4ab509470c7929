// The restricted unpickler and `auxft convert`'s reader (nn/torch_*.h) on
// files written by Debian's python3-torch (tests/nn/ref/torch_pickle_ref.py),
// against what torch itself and the Python converters write from them.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "nn/safetensors.h"
#include "nn/torch_checkpoint.h"
#include "nn/torch_convert.h"
#include "nn/torch_pickle.h"
#include "tests/support/reference.h"
#include "tests/support/temp_dirs.h"

namespace auxft::nn {
namespace {

namespace fs = std::filesystem;

const fs::path& fixtures() {
  static const fs::path d = testing::reference_dir("tests/nn/ref/torch_pickle_ref.py", "yolo");
  return d;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no error)";
}

// Same names in the same order, same dtype, shape and bytes.
void expect_bitwise_equal(const NamedTensors& got, const NamedTensors& want) {
  ASSERT_EQ(got.size(), want.size());
  for (size_t i = 0; i < got.size(); ++i) {
    SCOPED_TRACE(want[i].first);
    ASSERT_EQ(got[i].first, want[i].first);
    const Tensor &a = got[i].second, &b = want[i].second;
    ASSERT_EQ(a.dtype(), b.dtype());
    ASSERT_EQ(a.shape(), b.shape());
    ASSERT_EQ(0, std::memcmp(a.contiguous_copy().raw_data(), b.contiguous_copy().raw_data(),
                             static_cast<size_t>(a.numel()) * dtype_size(a.dtype())));
  }
}

TEST(TorchPickle, PlainStateDictEqualsTorchValuesBitForBit) {
  // float32 views sharing one storage (transpose, offset slice), float16 incl.
  // subnormal/inf/-0, bfloat16, float64 (rounded), int64 extremes, 0-d and empty tensors.
  const TorchCheckpoint ck((fixtures() / "plain.pt").string());
  const NamedTensors got = ck.state_dict(ck.root(), "state dict");
  expect_bitwise_equal(got, read_safetensors((fixtures() / "plain_expected.safetensors").string()).tensors);
  EXPECT_EQ(got[1].first, "f32_t");
  EXPECT_EQ(got[1].second.shape(), (Shape{5, 6}));
  EXPECT_DOUBLE_EQ(got[1].second.at({4, 1}), got[0].second.at({1, 4}));
}

void expect_like_python_converter(const std::string& name, char scale = 0) {
  SCOPED_TRACE(name);
  const ConvertedCheckpoint c =
      convert_torch_checkpoint((fixtures() / (name + ".pt")).string(), TorchModelKind::automatic, scale);
  const SafetensorsFile ref = read_safetensors((fixtures() / (name + "_ref.safetensors")).string());
  EXPECT_EQ(c.metadata, ref.metadata);
  expect_bitwise_equal(c.tensors, ref.tensors);
}

TEST(TorchPickle, UltralyticsCheckpointsConvertAsThePythonConverter) {
  // ckpt.pt: a dict with FP16 DetectionModel trees under 'model' and 'ema' (EMA taken), names with
  // non-ASCII and quotes, yaml scale, train_args with Namespace/set/numpy scalar/datetime;
  // ckpt_noema.pt: 'ema' None, no version; yolo_sd.pt: a plain state dict.
  expect_like_python_converter("ckpt");
  expect_like_python_converter("ckpt_noema");
  expect_like_python_converter("yolo_sd", 'n');
  const auto ema = convert_torch_checkpoint((fixtures() / "ckpt.pt").string(), TorchModelKind::yolo);
  const auto model = convert_torch_checkpoint((fixtures() / "ckpt_noema.pt").string(), TorchModelKind::yolo);
  EXPECT_NE(ema.tensors[0].second.to_vector(), model.tensors[0].second.to_vector()) << "ema and model must differ";
  EXPECT_EQ(ema.metadata.at("auxft.names"), "[\"person\", \"caf\\u00e9 \\\"au lait\\\"\", \"\\u732b\"]");
  EXPECT_EQ(ema.metadata.at("auxft.source"), "ultralytics 8.0.0 ckpt.pt");
}

TEST(TorchPickle, PythonJsonListEscapesAsJsonDumps) {
  EXPECT_EQ(python_json_list({}), "[]");
  EXPECT_EQ(python_json_list({"a\"b\\", "\xc3\xa9", "\xf0\x9f\x98\x80", "t\tn\n\x01\x7f"}),
            "[\"a\\\"b\\\\\", \"\\u00e9\", \"\\ud83d\\ude00\", \"t\\tn\\n\\u0001\x7f\"]");
}

// A protocol-2 pickle calling module.name(arg): GLOBAL at byte 2, then REDUCE.
std::string call_pickle(const std::string& module, const std::string& name) {
  std::string p = "\x80\x02";
  p += "c" + module + "\n" + name + "\n";
  p += "X";
  const std::string arg = "touch /tmp/never";
  const uint32_t n = static_cast<uint32_t>(arg.size());
  p.append(reinterpret_cast<const char*>(&n), 4);
  p += arg + "\x85R.";
  return p;
}

TEST(TorchPickle, DangerousGlobalsRefusedAtGlobalNaming) {
  for (const auto& [module, name] : std::vector<std::pair<std::string, std::string>>{
           {"os", "system"}, {"posix", "system"}, {"nt", "system"}, {"builtins", "eval"}, {"builtins", "exec"},
           {"builtins", "getattr"}, {"builtins", "__import__"}, {"__builtin__", "eval"}, {"subprocess", "Popen"},
           {"subprocess", "check_output"}, {"torch", "load"}, {"torch.nn.modules.conv", "_load"},
           {"ultralytics.utils", "yaml_load"}, {"collections", "defaultdict"}}) {
    SCOPED_TRACE(module + "." + name);
    EXPECT_FALSE(torch_pickle_global_allowed(module, name));
    const std::string e = error_of([&, m = module, n = name] { unpickle(call_pickle(m, n), "evil.pkl"); });
    EXPECT_NE(e.find("evil.pkl: byte 2: GLOBAL: global '" + module + "." + name + "' refused"), std::string::npos) << e;
  }
  // STACK_GLOBAL (protocol 4) takes the same check.
  const std::string p4 = std::string("\x80\x04\x8c\x02os\x8c\x06system\x93", 15) + "N\x85R.";
  EXPECT_NE(error_of([&] { unpickle(p4, "p4"); }).find("p4: byte 14: STACK_GLOBAL: global 'os.system' refused"),
            std::string::npos);
  EXPECT_TRUE(torch_pickle_global_allowed("ultralytics.nn.tasks", "DetectionModel"));
  EXPECT_TRUE(torch_pickle_global_allowed("torch._utils", "_rebuild_tensor_v2"));
}

TEST(TorchPickle, PythonWrittenMaliciousPicklesRefusedAndNeverRun) {
  const fs::path marker = fixtures() / "PWNED";
  const std::string raw = [&] {
    std::ifstream f(fixtures() / "evil.pkl", std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
  }();
  EXPECT_NE(error_of([&] { unpickle(raw, "evil.pkl"); }).find("global 'posix.system' refused"), std::string::npos);
  const std::string pt = (fixtures() / "evil.pt").string();
  const std::string e = error_of([&] { convert_torch_checkpoint(pt, TorchModelKind::automatic); });
  EXPECT_NE(e.find(pt + ": evil/data.pkl: byte "), std::string::npos) << e;
  EXPECT_NE(e.find("GLOBAL: global 'posix.system' refused"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(marker));
}

TEST(TorchPickle, AllowedNamesAreNeverCalledBeyondTheirRole) {
  // A dtype is a value: calling it is refused; so is instantiating a storage class or a rebuild function.
  EXPECT_NE(error_of([] { unpickle(call_pickle("torch", "float16"), "f"); }).find("REDUCE: calling global torch.float16 refused"),
            std::string::npos);
  const std::string newobj = "\x80\x02" "ctorch\nFloatStorage\n)\x81.";
  EXPECT_NE(error_of([&] { unpickle(newobj, "f"); }).find("NEWOBJ: instantiating global torch.FloatStorage refused"),
            std::string::npos);
  // INST (protocol 0's call) and an unknown opcode.
  EXPECT_NE(error_of([] { unpickle("(ios\nsystem\n.", "f"); }).find("byte 1: INST: refused"), std::string::npos);
  EXPECT_NE(error_of([] { unpickle("\x80\x02\xff.", "f"); }).find("byte 2: opcode 0xff: not a pickle opcode"),
            std::string::npos);
  // A persistent id that is not a storage.
  EXPECT_NE(error_of([] { unpickle("\x80\x02K\x01Q.", "f"); }).find("BINPERSID: a persistent id other than"),
            std::string::npos);
}

TEST(TorchPickle, TruncatedOrCorruptInputIsAnErrorNeverACrash) {
  std::ifstream f(fixtures() / "plain.pt", std::ios::binary);
  const std::string file(std::istreambuf_iterator<char>(f), {});
  const TorchZip zip((fixtures() / "plain.pt").string());
  const std::string pkl(zip.archive_entry("data.pkl"));
  for (size_t n = 0; n < pkl.size(); ++n)  // every truncation
    EXPECT_NE(error_of([&] { unpickle(pkl.substr(0, n), "cut"); }).find("cut: byte "), std::string::npos) << n;
  std::mt19937 rng(7);
  for (int trial = 0; trial < 2000; ++trial) {  // random byte flips: a value or an error, nothing else
    std::string bad = pkl;
    for (int k = 0; k < 3; ++k) bad[rng() % bad.size()] = static_cast<char>(rng());
    try {
      unpickle(bad, "flip");
    } catch (const std::runtime_error&) {
    }
  }
  const fs::path dir = testing::process_temp_dir("torch_pickle_test");
  const auto write = [&](const std::string& name, const std::string& bytes) {
    std::ofstream(dir / name, std::ios::binary) << bytes;
    return (dir / name).string();
  };
  const std::string half = write("half.pt", file.substr(0, file.size() / 2));
  EXPECT_NE(error_of([&] { TorchCheckpoint{half}; }).find(half + ": truncated or corrupt zip"), std::string::npos);
  const std::string junk = write("junk.pt", "hello, not a checkpoint");
  EXPECT_NE(error_of([&] { TorchCheckpoint{junk}; }).find(junk + ": not a zip archive"), std::string::npos);
  const std::string legacy = write("legacy.pt", "\x80\x02\x8a\x0a" "legacy");
  EXPECT_NE(error_of([&] { TorchCheckpoint{legacy}; }).find("legacy"), std::string::npos);
  // A storage missing from the central directory: the tensor that needs it is refused, naming the file.
  std::string renamed = file;
  const size_t at = renamed.rfind("plain/data/0");  // the central directory's copy of the name
  ASSERT_NE(at, std::string::npos);
  renamed[at + 11] = 'X';
  const std::string path = write("renamed.pt", renamed);
  const TorchCheckpoint ck(path);
  EXPECT_NE(error_of([&] { ck.state_dict(ck.root(), "sd"); }).find(path + ": the archive has no entry 'plain/data/0'"),
            std::string::npos);
}

TEST(TorchPickle, Dinov2HubCheckpointConvertsAsThePythonConverter) {
  const fs::path d = testing::reference_dir("tests/nn/ref/torch_pickle_ref.py", "dinov2");
  const ConvertedCheckpoint c = convert_torch_checkpoint((d / "dino.pth").string(), TorchModelKind::automatic);
  EXPECT_EQ(c.kind, TorchModelKind::dinov2);
  const SafetensorsFile ref = read_safetensors((d / "dino_ref.safetensors").string());
  EXPECT_EQ(c.metadata, ref.metadata);
  expect_bitwise_equal(c.tensors, ref.tensors);
  // As yolo it is refused by name.
  EXPECT_NE(error_of([&] { convert_torch_checkpoint((d / "dino.pth").string(), TorchModelKind::yolo); })
                .find("dino.pth: not a YOLOv8 detection state dict"),
            std::string::npos);
}

}  // namespace
}  // namespace auxft::nn
