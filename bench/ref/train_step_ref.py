#!/usr/bin/env python3
"""PyTorch side of bench/bench_train.cpp: one training step (zero_grad,
train-mode forward, loss, backward, Adam step) of our own torch YOLOv8
(tests/nn/ref/yolov8_ref.py) with or without the 3x3 AuXFT Translator.
loss = sum of the three head maps' means [+ sum_i MSE + L1 (R_i, O)] with a
fixed random oracle target O. Prints one JSON line: ms per image and the
peak resident memory.

Usage: train_step_ref.py --threads N --imgsz S --batch B --grid G [--translator] [--iters K]"""
import argparse
import json
import os
import resource
import sys
import time

import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests", "nn", "ref"))
from yolov8_ref import YOLOv8  # noqa: E402


class Translator(torch.nn.Module):
    def __init__(self, ch=(64, 128, 256), dim=384):
        super().__init__()
        self.fmap1, self.fmap2, self.fmap3 = (torch.nn.Conv2d(c, dim, 3, padding=1, bias=False) for c in ch)

    def forward(self, feats, grid):
        y1 = F.interpolate(self.fmap1(feats[0]), size=grid, mode="area")
        y2 = F.interpolate(self.fmap2(feats[1]), size=grid, mode="bilinear", align_corners=True)
        y3 = F.interpolate(self.fmap3(feats[2]), size=grid, mode="bicubic", align_corners=True)
        return y3 + y2 + y1, y3 + y2, y3


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--imgsz", type=int, default=672)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--grid", type=int, default=48)
    ap.add_argument("--iters", type=int, default=3)
    ap.add_argument("--translator", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    model = YOLOv8("n", 31)
    feats = {}
    # The neck outputs (layers 15, 18, 21) feed Detect: capture them with a hook.
    model.model[22].register_forward_pre_hook(lambda m, inp: feats.__setitem__("p", inp[0]))
    tr = Translator() if a.translator else None
    params = list(model.parameters()) + (list(tr.parameters()) if tr else [])
    opt = torch.optim.Adam(params, lr=1e-3, betas=(0.937, 0.999), weight_decay=1e-4)
    model.train()
    x = torch.rand(a.batch, 3, a.imgsz, a.imgsz)
    target = torch.randn(a.batch, 384, a.grid, a.grid)

    def step():
        opt.zero_grad(set_to_none=True)
        maps = model(x)
        loss = sum(t.mean() for t in maps)
        if tr is not None:
            for r in tr(feats["p"], (a.grid, a.grid)):
                loss = loss + F.mse_loss(r, target) + F.l1_loss(r, target)
        loss.backward()
        opt.step()

    step()  # warm-up
    times = []
    for _ in range(a.iters):
        t0 = time.perf_counter()
        step()
        times.append((time.perf_counter() - t0) * 1000)
    ms = sorted(times)[len(times) // 2] / a.batch
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps({"ms_per_image": ms, "peak_rss_mb": peak_mb}), flush=True)


if __name__ == "__main__":
    main()
