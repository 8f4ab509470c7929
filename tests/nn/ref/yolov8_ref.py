#!/usr/bin/env python3
"""An independent PyTorch YOLOv8, written from ../shared/spec/yolov8.md (not from
ultralytics code), used as the reference for tests/nn/yolov8_parity_test.cpp and
as the PyTorch side of bench/bench_yolo.cpp.

  yolov8_ref.py parity OUT_DIR
      For each case (scale, nc, imgsz) writes, under OUT_DIR:
        weights_<scale><nc>.safetensors   seeded random weights AND random BN
                                          running stats, ultralytics names
        <scale><nc>_<imgsz>/x.npy         input [1, 3, imgsz, imgsz]
        <scale><nc>_<imgsz>/y.npy         eval-mode decoded output [1, 4+nc, A]
        <scale><nc>_<imgsz>/map{0,1,2}.npy  train-mode raw maps
        <scale><nc>_<imgsz>/cot{0,1,2}.npy  cotangents R_l of the loss sum_l <map_l, R_l>  (*)
        <scale><nc>_<imgsz>/grads.safetensors    d loss / d parameter (trainable ones)    (*)
        <scale><nc>_<imgsz>/buffers.safetensors  BN buffers after that train step
      and finally OUT_DIR/DONE. (*): only the BACKWARD cases.
  yolov8_ref.py bench --threads N [--scale n --imgsz 640 --iters K --train-imgsz 672 --train-batch 4]
      Prints one JSON line {"eval_ms": ..., "train_ms_per_image": ...}.
  yolov8_ref.py count --scale s --nc 31
      Prints the parameter count.
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "scripts"))
from safetensors_io import save_safetensors  # noqa: E402

SCALES = {  # depth, width, max_channels
    "n": (0.33, 0.25, 1024),
    "s": (0.33, 0.50, 1024),
    "m": (0.67, 0.75, 768),
    "l": (1.00, 1.00, 512),
    "x": (1.00, 1.25, 512),
}
REG_MAX = 16


# ---- the model ------------------------------------------------------------------
class Conv(nn.Module):
    """conv (no bias, pad k//2) -> BN(eps 1e-3, momentum 0.03) -> SiLU."""

    def __init__(self, c1, c2, k=1, s=1):
        super().__init__()
        self.conv = nn.Conv2d(c1, c2, k, s, k // 2, bias=False)
        self.bn = nn.BatchNorm2d(c2, eps=1e-3, momentum=0.03)

    def forward(self, x):
        return F.silu(self.bn(self.conv(x)))


class Bottleneck(nn.Module):
    def __init__(self, c1, c2, shortcut):
        super().__init__()
        self.cv1 = Conv(c1, c2, 3)
        self.cv2 = Conv(c2, c2, 3)
        self.add = shortcut and c1 == c2

    def forward(self, x):
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C2f(nn.Module):
    def __init__(self, c1, c2, n, shortcut):
        super().__init__()
        self.c = int(c2 * 0.5)
        self.cv1 = Conv(c1, 2 * self.c)
        self.cv2 = Conv((2 + n) * self.c, c2)
        self.m = nn.ModuleList(Bottleneck(self.c, self.c, shortcut) for _ in range(n))

    def forward(self, x):
        y = list(torch.chunk(self.cv1(x), 2, dim=1))
        for b in self.m:
            y.append(b(y[-1]))
        return self.cv2(torch.cat(y, 1))


class SPPF(nn.Module):
    def __init__(self, c1, c2, k=5):
        super().__init__()
        c_ = c1 // 2
        self.cv1 = Conv(c1, c_)
        self.cv2 = Conv(4 * c_, c2)
        self.k = k

    def forward(self, x):
        x = self.cv1(x)
        pools = [x]
        for _ in range(3):
            pools.append(F.max_pool2d(pools[-1], self.k, 1, self.k // 2))
        return self.cv2(torch.cat(pools, 1))


class Upsample(nn.Module):
    def forward(self, x):
        return F.interpolate(x, scale_factor=2, mode="nearest")


class Concat(nn.Module):
    def forward(self, xs):
        return torch.cat(xs, 1)


class DFL(nn.Module):
    """Softmax over 16 bins, then a fixed 1x1 conv with weights 0..15 (the expectation)."""

    def __init__(self):
        super().__init__()
        self.conv = nn.Conv2d(REG_MAX, 1, 1, bias=False)
        self.conv.weight.requires_grad_(False)
        with torch.no_grad():
            self.conv.weight.copy_(torch.arange(REG_MAX, dtype=torch.float32).view(1, REG_MAX, 1, 1))

    def forward(self, box):  # [B, 64, A] -> [B, 4, A]
        b, _, a = box.shape
        p = box.view(b, 4, REG_MAX, a).transpose(2, 1).softmax(1)  # [B, 16, 4, A]
        return self.conv(p).view(b, 4, a)


class Detect(nn.Module):
    def __init__(self, nc, ch):
        super().__init__()
        self.nc = nc
        c2 = max(16, ch[0] // 4, 4 * REG_MAX)
        c3 = max(ch[0], min(nc, 100))
        self.cv2 = nn.ModuleList(
            nn.Sequential(Conv(c, c2, 3), Conv(c2, c2, 3), nn.Conv2d(c2, 4 * REG_MAX, 1)) for c in ch)
        self.cv3 = nn.ModuleList(nn.Sequential(Conv(c, c3, 3), Conv(c3, c3, 3), nn.Conv2d(c3, nc, 1)) for c in ch)
        self.dfl = DFL()
        self.stride = [8.0, 16.0, 32.0]

    def forward(self, xs):
        maps = [torch.cat([self.cv2[i](x), self.cv3[i](x)], 1) for i, x in enumerate(xs)]
        if self.training:
            return maps
        b = maps[0].shape[0]
        # anchors: level-major, row-major inside a level, centres at +0.5 (grid units)
        pts, strides = [], []
        for m, s in zip(maps, self.stride):
            h, w = m.shape[2:]
            sy, sx = torch.meshgrid(torch.arange(h, dtype=torch.float32) + 0.5,
                                    torch.arange(w, dtype=torch.float32) + 0.5, indexing="ij")
            pts.append(torch.stack([sx.reshape(-1), sy.reshape(-1)], 0))
            strides.append(torch.full((1, h * w), s))
        anchors = torch.cat(pts, 1).unsqueeze(0)     # [1, 2, A]
        stride = torch.cat(strides, 1).unsqueeze(0)  # [1, 1, A]
        flat = torch.cat([m.reshape(b, m.shape[1], -1) for m in maps], 2)
        box, cls = flat.split([4 * REG_MAX, self.nc], 1)
        lt, rb = self.dfl(box).chunk(2, 1)
        x1y1, x2y2 = anchors - lt, anchors + rb
        xywh = torch.cat([(x1y1 + x2y2) / 2, x2y2 - x1y1], 1) * stride
        return torch.cat([xywh, cls.sigmoid()], 1), maps


def channels(c, width, max_ch):
    return int(math.ceil(min(c, max_ch) * width / 8) * 8)


def repeats(n, depth):
    return max(round(n * depth), 1) if n > 1 else n


class YOLOv8(nn.Module):
    def __init__(self, scale="n", nc=80):
        super().__init__()
        depth, width, mc = SCALES[scale]
        C = lambda c: channels(c, width, mc)  # noqa: E731
        N = lambda n: repeats(n, depth)  # noqa: E731
        layers = [
            Conv(3, C(64), 3, 2), Conv(C(64), C(128), 3, 2), C2f(C(128), C(128), N(3), True),
            Conv(C(128), C(256), 3, 2), C2f(C(256), C(256), N(6), True),
            Conv(C(256), C(512), 3, 2), C2f(C(512), C(512), N(6), True),
            Conv(C(512), C(1024), 3, 2), C2f(C(1024), C(1024), N(3), True), SPPF(C(1024), C(1024)),
            Upsample(), Concat(), C2f(C(1024) + C(512), C(512), N(3), False),
            Upsample(), Concat(), C2f(C(512) + C(256), C(256), N(3), False),
            Conv(C(256), C(256), 3, 2), Concat(), C2f(C(256) + C(512), C(512), N(3), False),
            Conv(C(512), C(512), 3, 2), Concat(), C2f(C(512) + C(1024), C(1024), N(3), False),
            Detect(nc, [C(256), C(512), C(1024)]),
        ]
        self.model = nn.ModuleList(layers)

    def forward(self, x):
        m = self.model
        out = {}
        for i in range(10):  # backbone
            x = m[i](x)
            out[i] = x
        x = m[12](m[11]([m[10](out[9]), out[6]]))
        out[12] = x
        x = m[15](m[14]([m[13](x), out[4]]))
        out[15] = x
        x = m[18](m[17]([m[16](x), out[12]]))
        out[18] = x
        x = m[21](m[20]([m[19](x), out[9]]))
        return m[22]([out[15], out[18], x])


# ---- safetensors (own writer: 8-byte LE header length + JSON + raw data) ---------


# ---- seeded random state ---------------------------------------------------------
def randomize(model, seed):
    """Random conv weights/biases (torch default init, seeded), random BN affine
    parameters, and random running statistics calibrated on a random image so
    eval-mode activations stay in a sensible range."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for mod in model.modules():
            if isinstance(mod, nn.Conv2d) and mod.weight.requires_grad:
                bound = 1.0 / math.sqrt(mod.weight[0].numel())
                mod.weight.copy_((torch.rand(mod.weight.shape, generator=g) * 2 - 1) * bound)
                if mod.bias is not None:
                    mod.bias.copy_((torch.rand(mod.bias.shape, generator=g) * 2 - 1) * bound)
            elif isinstance(mod, nn.BatchNorm2d):
                mod.weight.copy_(torch.rand(mod.weight.shape, generator=g) + 0.5)
                mod.bias.copy_(torch.randn(mod.bias.shape, generator=g) * 0.2)
        # Running stats: one training forward with momentum 1 (running = batch
        # stats of a random 256x256 image), then perturbed.
        bns = [m for m in model.modules() if isinstance(m, nn.BatchNorm2d)]
        for bn in bns:
            bn.momentum = 1.0
        model.train()
        model(torch.rand((1, 3, 256, 256), generator=g))
        for bn in bns:
            bn.momentum = 0.03
            sd = bn.running_var.sqrt()
            bn.running_mean.add_(torch.randn(bn.running_mean.shape, generator=g) * 0.1 * sd)
            bn.running_var.mul_(torch.rand(bn.running_var.shape, generator=g) * 0.7 + 0.7)
            bn.num_batches_tracked.fill_(int(torch.randint(1, 1000, (1,), generator=g)))


def sppf_min_gap(model, x):
    """Smallest gap, over every window of SPPF's three chained k5 pools (= k5,
    k9, k13 windows on its input), between the largest and second largest
    input value. The max-pool gradient is discontinuous at ties: where the gap
    is within float32 rounding, two correct implementations may send the
    gradient to different elements, so the backward cases use inputs whose
    gap exceeds MIN_POOL_GAP (R15: keep inputs away from kinks)."""
    feats = {}
    h = model.model[9].cv1.register_forward_hook(lambda mod, i, o: feats.__setitem__("x", o.detach().double()))
    model.train()
    with torch.no_grad():
        model(x)
    h.remove()
    return min(float(window_gap(feats["x"], k).min()) for k in (5, 9, 13))


def window_gap(t, k):
    """Largest minus second largest value in every k x k window (stride 1,
    -inf padding k//2) of t [B, C, H, W], separably: the top two of each
    row segment, then the top two of k such pairs."""
    p = k // 2
    rows = F.pad(t, (p, p, p, p), value=-float("inf")).unfold(3, k, 1).topk(2, dim=-1).values  # [B,C,H+2p,W,2]
    cols = rows.unfold(2, k, 1)  # [B, C, H, W, 2, k]
    top = cols.reshape(*cols.shape[:4], 2 * k).topk(2, dim=-1).values
    return top[..., 0] - top[..., 1]


MIN_POOL_GAP = 1e-5


# ---- commands ----------------------------------------------------------------------
CASES = [(s, nc, sz) for s in ("n", "s") for nc in (80, 31) for sz in (640, 672)]
# Cases that also check the backward: each scale with both class counts and
# both sizes, so every combination's factor is covered at half the cost.
BACKWARD = {("n", 80, 640), ("n", 31, 672), ("s", 80, 672), ("s", 31, 640)}


def cmd_parity(out):
    torch.set_num_threads(int(os.environ.get("AUXFT_REF_THREADS", "1")))
    os.makedirs(out, exist_ok=True)
    models = {}
    for si, (scale, nc, _) in enumerate(CASES):
        if (scale, nc) in models:
            continue
        torch.manual_seed(1000 + si)
        m = YOLOv8(scale, nc)
        randomize(m, 2000 + si)
        sd = {k: v.clone() for k, v in m.state_dict().items()}
        save_safetensors(os.path.join(out, f"weights_{scale}{nc}.safetensors"), sd,
                         {"auxft.model": f"yolov8{scale}", "auxft.nc": str(nc)})
        models[(scale, nc)] = (m, sd)
    for ci, (scale, nc, sz) in enumerate(CASES):
        m, sd = models[(scale, nc)]
        m.load_state_dict(sd)
        d = os.path.join(out, f"{scale}{nc}_{sz}")
        os.makedirs(d, exist_ok=True)
        backward = (scale, nc, sz) in BACKWARD
        for attempt in range(50):
            g = torch.Generator().manual_seed(3000 + 100 * ci + attempt)
            x = torch.rand((1, 3, sz, sz), generator=g)
            if not backward:
                break
            gap = sppf_min_gap(m, x)
            if gap > MIN_POOL_GAP:
                break
            print(f"yolov8_ref: case {scale}{nc}_{sz}: input {attempt} has an SPPF near-tie ({gap:.2g}), next",
                  flush=True)
        else:
            raise RuntimeError("no input without SPPF near-ties found")
        m.load_state_dict(sd)  # undo the probe's running-stat update
        np.save(os.path.join(d, "x.npy"), x.numpy())
        m.eval()
        with torch.no_grad():
            y, _ = m(x)
        np.save(os.path.join(d, "y.npy"), y.numpy())
        # One training step: forward, and (BACKWARD cases) the backward of the
        # fixed scalar loss L = sum_l <map_l, R_l> with seeded R_l.
        m.train()
        m.zero_grad(set_to_none=True)
        with torch.set_grad_enabled(backward):
            maps = m(x)
        for i, t in enumerate(maps):
            np.save(os.path.join(d, f"map{i}.npy"), t.detach().numpy())
        if backward:
            cots = [torch.randn(t.shape, generator=g) for t in maps]
            loss = sum((t * r).sum() for t, r in zip(maps, cots))
            loss.backward()
            for i, r in enumerate(cots):
                np.save(os.path.join(d, f"cot{i}.npy"), r.numpy())
            save_safetensors(os.path.join(d, "grads.safetensors"),
                             {n: p.grad for n, p in m.named_parameters() if p.requires_grad})
        save_safetensors(os.path.join(d, "buffers.safetensors"), dict(m.named_buffers()))
        print(f"yolov8_ref: case {scale}{nc}_{sz}: y {tuple(y.shape)}", flush=True)
    with open(os.path.join(out, "DONE"), "w") as f:
        f.write("ok\n")


def median_ms(f, runs):
    f()  # warm-up
    t = []
    for _ in range(runs):
        t0 = time.perf_counter()
        f()
        t.append((time.perf_counter() - t0) * 1000)
    return sorted(t)[len(t) // 2]


def cmd_bench(a):
    """Same protocol as bench/bench_yolo.cpp: median of runs after a warm-up."""
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    m = YOLOv8(a.scale, a.nc)
    m.eval()
    x = torch.rand(1, 3, a.imgsz, a.imgsz)

    def infer():
        with torch.no_grad():
            m(x)

    res = {"threads": a.threads, "eval_ms": median_ms(infer, a.iters)}
    if a.train_iters > 0:
        m.train()
        xb = torch.rand(a.train_batch, 3, a.train_imgsz, a.train_imgsz)

        def step():
            m.zero_grad(set_to_none=True)
            loss = sum(t.mean() for t in m(xb))
            loss.backward()

        res["train_ms_per_image"] = median_ms(step, a.train_iters) / a.train_batch
    print(json.dumps(res), flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("parity")
    p.add_argument("out")
    b = sub.add_parser("bench")
    b.add_argument("--threads", type=int, default=1)
    b.add_argument("--scale", default="n")
    b.add_argument("--nc", type=int, default=80)
    b.add_argument("--imgsz", type=int, default=640)
    b.add_argument("--iters", type=int, default=10)
    b.add_argument("--train-imgsz", type=int, default=672)
    b.add_argument("--train-batch", type=int, default=4)
    b.add_argument("--train-iters", type=int, default=3)
    c = sub.add_parser("count")
    c.add_argument("--scale", default="n")
    c.add_argument("--nc", type=int, default=80)
    a = ap.parse_args()
    if a.cmd == "parity":
        cmd_parity(a.out)
    elif a.cmd == "bench":
        cmd_bench(a)
    else:
        m = YOLOv8(a.scale, a.nc)
        print(sum(p.numel() for p in m.parameters()), len(m.state_dict()))


if __name__ == "__main__":
    sys.exit(main())
