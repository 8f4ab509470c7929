// auxft convert: a PyTorch checkpoint (.pt / .pth) to safetensors, without Python.
//
//   auxft convert yolov8n.pt [-o yolov8n.safetensors] [--scale n|s|m|l|x] [--kind auto|yolo|dinov2]
//   auxft convert dinov2_vits14_pretrain.pth -o dinov2_vits14.safetensors
//
// Writes what scripts/convert_ultralytics.py / convert_dinov2.py write from
// the same file (nn/torch_convert.h). The pickle inside the .pt is read by a
// restricted unpickler that runs no code from the file (nn/torch_pickle.h):
// a file naming anything outside the globals PyTorch and ultralytics use is
// refused with the global and its byte offset.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>

#include "apps/command.h"
#include "nn/safetensors.h"
#include "nn/torch_convert.h"

namespace auxft::apps {
namespace {

struct ConvertArgs {
  std::string input, out, scale, kind = "auto";
};

void run_convert(const ConvertArgs& a) {
  namespace fs = std::filesystem;
  const std::string out = a.out.empty() ? fs::path(a.input).replace_extension(".safetensors").string() : a.out;
  std::error_code ec;
  if (fs::exists(out, ec) && fs::equivalent(out, a.input, ec))
    throw std::invalid_argument("-o " + out + ": is the input file itself");
  const nn::TorchModelKind kind = a.kind == "yolo" ? nn::TorchModelKind::yolo
                                  : a.kind == "dinov2" ? nn::TorchModelKind::dinov2
                                                       : nn::TorchModelKind::automatic;
  const nn::ConvertedCheckpoint c = nn::convert_torch_checkpoint(a.input, kind, a.scale.empty() ? 0 : a.scale[0]);
  nn::write_safetensors(out, c.tensors, c.metadata);
  std::printf("%s -> %s: %s\n", a.input.c_str(), out.c_str(), c.summary.c_str());
}

void setup_convert(CLI::App& root) {
  auto a = std::make_shared<ConvertArgs>();
  CLI::App* cmd = root.add_subcommand(
      "convert", "Convert a PyTorch checkpoint (ultralytics YOLOv8 .pt, a state dict, DINOv2 .pth) to safetensors");
  cmd->footer(
      "Reads torch.save zip files without Python: the pickle is run by a restricted unpickler that executes\n"
      "nothing and refuses any global outside those PyTorch/ultralytics checkpoints use. YOLOv8: the EMA\n"
      "weights when present, else 'model'; FP16 -> float32; ultralytics names; metadata auxft.model, auxft.nc,\n"
      "auxft.names, auxft.source. DINOv2 ViT-S/14: torch-hub or Hugging Face names, shapes checked.");
  cmd->add_option("input", a->input, "checkpoint (.pt / .pth)")->required()->check(CLI::ExistingFile);
  cmd->add_option("-o,--out", a->out, "output .safetensors (default: the input with .safetensors)");
  cmd->add_option("--scale", a->scale, "YOLOv8 scale when neither the checkpoint nor the file name tells it")
      ->check(CLI::IsMember({"n", "s", "m", "l", "x"}));
  cmd->add_option("--kind", a->kind, "auto (DINOv2 when the state dict has cls_token) | yolo | dinov2")
      ->check(CLI::IsMember({"auto", "yolo", "dinov2"}))
      ->capture_default_str();
  cmd->callback([a] { run_convert(*a); });
}

}  // namespace

AUXFT_REGISTER_COMMAND(convert, setup_convert);

}  // namespace auxft::apps
