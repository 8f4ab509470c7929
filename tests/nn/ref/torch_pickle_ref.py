#!/usr/bin/env python3
"""Fixtures for tests/nn/torch_pickle_test.cpp and tests/apps/convert_cli_test.cpp:
torch.save files written by Debian's python3-torch, and what the Python
converters (scripts/convert_ultralytics.py, scripts/convert_dinov2.py) write
from them, as the expected output of `auxft convert`.

  torch_pickle_ref.py OUT_DIR yolo     plain.pt (+ plain_expected.safetensors), yolo_sd.pt,
                                       ckpt.pt, ckpt_noema.pt (module trees of a stand-in
                                       `ultralytics` package under OUT_DIR/pkg), each with
                                       <name>_ref.safetensors from convert_ultralytics.py,
                                       evil.pt / evil.pkl (os.system in __reduce__)
  torch_pickle_ref.py OUT_DIR dinov2   dino.pth (ViT-S/14 hub names, FP16) + dino_ref.safetensors
"""
import argparse
import collections
import datetime
import os
import pickle
import subprocess
import sys

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPTS = os.path.join(HERE, "..", "..", "..", "scripts")
sys.path.insert(0, SCRIPTS)
sys.path.insert(0, HERE)
from safetensors_io import save_safetensors  # noqa: E402

# A stand-in for the ultralytics package: the reference model's classes, re-homed
# under ultralytics' module names so the pickle names them as a real .pt does.
PKG = {
    "ultralytics/__init__.py": "",
    "ultralytics/nn/__init__.py": "",
    "ultralytics/nn/modules/__init__.py": "",
    "ultralytics/nn/modules/conv.py": "from yolov8_ref import Conv, Concat\n"
                                      "for c in (Conv, Concat): c.__module__ = __name__\n",
    "ultralytics/nn/modules/block.py": "from yolov8_ref import Bottleneck, C2f, SPPF, DFL, Upsample\n"
                                       "for c in (Bottleneck, C2f, SPPF, DFL, Upsample): c.__module__ = __name__\n",
    "ultralytics/nn/modules/head.py": "from yolov8_ref import Detect\nDetect.__module__ = __name__\n",
    "ultralytics/nn/tasks.py": (
        "import torch\nimport ultralytics.nn.modules.conv, ultralytics.nn.modules.block, ultralytics.nn.modules.head\n"
        "from yolov8_ref import YOLOv8\n"
        "class DetectionModel(YOLOv8):\n"
        "    def __init__(self, scale, nc, names):\n"
        "        super().__init__(scale, nc)\n"
        "        self.names = names\n"
        "        self.yaml = {'nc': nc, 'scale': scale, 'yaml_file': 'yolov8' + scale + '.yaml'}\n"
        "        self.stride = torch.tensor([8.0, 16.0, 32.0])\n"
        "        self.register_buffer('scratch', torch.zeros(2), persistent=False)\n"),
}


def convert_ultralytics(out, name, *extra):
    env = dict(os.environ, PYTHONPATH=os.path.join(out, "pkg") + os.pathsep + HERE)
    subprocess.run([sys.executable, os.path.join(SCRIPTS, "convert_ultralytics.py"), os.path.join(out, name + ".pt"),
                    "-o", os.path.join(out, name + "_ref.safetensors"), *extra], check=True, env=env,
                   stdout=subprocess.DEVNULL)


class Evil:
    """Unpickled by Python, this runs `touch <marker>`: the tests check the marker never appears."""
    marker = ""

    def __reduce__(self):
        return os.system, ("touch " + Evil.marker,)


def cmd_yolo(out):
    torch.manual_seed(0)
    base = torch.randn(6, 5)
    plain = collections.OrderedDict()
    plain["f32"] = base
    plain["f32_t"] = base.t()                  # shares base's storage, strides (1, 5)
    plain["f32_slice"] = base[2:, 1:4]         # offset 11, strides (5, 1)
    plain["f16"] = (torch.randn(3, 4) * 100).half()
    plain["f16_special"] = torch.tensor([0.0, -0.0, 6e-8, -1e-5, 65504.0, float("inf"), -float("inf")]).half()
    plain["bf16"] = torch.randn(5).bfloat16()
    plain["f64"] = torch.randn(4, dtype=torch.float64)
    plain["i64"] = torch.tensor([-3, 0, 2 ** 40, -(2 ** 62)], dtype=torch.int64)
    plain["scalar"] = torch.tensor(7)
    plain["empty"] = torch.zeros(0, 3)
    torch.save(plain, os.path.join(out, "plain.pt"))
    save_safetensors(os.path.join(out, "plain_expected.safetensors"),
                     {k: (v.float() if v.is_floating_point() else v) for k, v in plain.items()})

    import yolov8_ref
    m = yolov8_ref.YOLOv8("n", 3)
    yolov8_ref.randomize(m, 11)
    torch.save(m.state_dict(), os.path.join(out, "yolo_sd.pt"))
    convert_ultralytics(out, "yolo_sd", "--scale", "n")

    for path, text in PKG.items():
        os.makedirs(os.path.dirname(os.path.join(out, "pkg", path)), exist_ok=True)
        with open(os.path.join(out, "pkg", path), "w") as f:
            f.write(text)
    sys.path.insert(0, os.path.join(out, "pkg"))
    from ultralytics.nn.tasks import DetectionModel
    names = {0: "person", 1: "caf\u00e9 \"au lait\"", 2: "\u732b"}
    model, ema = DetectionModel("n", 3, names), DetectionModel("n", 3, names)
    yolov8_ref.randomize(model, 12)
    yolov8_ref.randomize(ema, 13)
    train_args = {"imgsz": 640, "lr0": 0.01, "data": "coco.yaml", "amp": True, "ns": argparse.Namespace(a=1),
                  "tags": {"x", "y"}, "best": np.float64(0.5), "when": datetime.datetime(2023, 1, 2)}
    ckpt = {"date": "2023-01-02T00:00:00", "version": "8.0.0", "epoch": -1, "best_fitness": None,
            "model": model.half(), "ema": ema.half(), "updates": 100, "optimizer": None, "train_args": train_args}
    torch.save(ckpt, os.path.join(out, "ckpt.pt"))
    convert_ultralytics(out, "ckpt")
    ckpt["ema"] = None
    del ckpt["version"]
    torch.save(ckpt, os.path.join(out, "ckpt_noema.pt"))
    convert_ultralytics(out, "ckpt_noema")

    Evil.marker = os.path.join(out, "PWNED")
    torch.save({"model": Evil()}, os.path.join(out, "evil.pt"))
    with open(os.path.join(out, "evil.pkl"), "wb") as f:
        pickle.dump(Evil(), f, protocol=2)


def cmd_dinov2(out):
    import convert_dinov2
    g = torch.Generator().manual_seed(5)
    sd = collections.OrderedDict((k, torch.randn(s, generator=g).half()) for k, s in convert_dinov2.hub_shapes().items())
    torch.save(sd, os.path.join(out, "dino.pth"))
    subprocess.run([sys.executable, os.path.join(SCRIPTS, "convert_dinov2.py"), os.path.join(out, "dino.pth"),
                    os.path.join(out, "dino_ref.safetensors")], check=True, stdout=subprocess.DEVNULL)


def main():
    out, what = sys.argv[1], sys.argv[2]
    os.makedirs(out, exist_ok=True)
    torch.set_num_threads(1)
    {"yolo": cmd_yolo, "dinov2": cmd_dinov2}[what](out)


if __name__ == "__main__":
    main()
