#!/usr/bin/env python3
"""PyTorch reference of the AuXFT Translator (spec auxft.md §1.2), written
from the spec. Usage: translator_ref.py OUT_DIR. For each variant it saves
seeded inputs P3/P4/P5, the weights (as .npy, keyed by our names) and R1, R2, R3."""
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

torch.set_default_dtype(torch.float64)
CH = (8, 12, 16)
D = 20
SIZES = ((12, 12), (6, 6), (3, 3))   # P3/P4/P5 at a 96 input; oracle grid 7x7
GRID = (7, 7)


def spatial(level, x, rule):
    if rule == "reference":
        mode = ("area", "bilinear", "bicubic")[level]
    else:
        rho = GRID[0] / x.shape[2]
        mode = "area" if rho < 0.9 else ("bicubic" if rho >= 1.1 else "bilinear")
    if mode == "area":
        return F.interpolate(x, size=GRID, mode="area")
    return F.interpolate(x, size=GRID, mode=mode, align_corners=True)


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    g = torch.Generator().manual_seed(11)
    feats = [torch.randn(2, c, h, w, generator=g) for c, (h, w) in zip(CH, SIZES)]
    for i, f in enumerate(feats):
        np.save(os.path.join(out, f"p{i}.npy"), f.numpy())
    for variant in ("1x1", "3x3", "5x5", "3x3-nonlinear"):
        weights = {}
        outs = []
        for l, f in enumerate(feats):
            if variant == "3x3-nonlinear":
                w1 = torch.randn(4 * CH[l], CH[l], 3, 3, generator=g) * 0.2
                w2 = torch.randn(D, 4 * CH[l], 3, 3, generator=g) * 0.1
                weights[f"fmap1{l + 1}.weight"] = w1
                weights[f"fmap2{l + 1}.weight"] = w2
                y = F.conv2d(F.relu(F.conv2d(f, w1, padding=1)), w2, padding=1)
            else:
                k = int(variant[0])
                w = torch.randn(D, CH[l], k, k, generator=g) * 0.2
                weights[f"fmap{l + 1}.weight"] = w
                y = F.conv2d(f, w, padding=k // 2)
            outs.append(y)
        for rule in ("reference", "paper"):
            s = [spatial(l, y, rule) for l, y in enumerate(outs)]
            r3 = s[2]
            r2 = r3 + s[1]
            r1 = r2 + s[0]
            d = os.path.join(out, f"{variant}_{rule}")
            os.makedirs(d, exist_ok=True)
            for name, w in weights.items():
                np.save(os.path.join(d, name + ".npy"), w.numpy())
            for i, r in enumerate((r1, r2, r3)):
                np.save(os.path.join(d, f"r{i + 1}.npy"), r.numpy())


if __name__ == "__main__":
    main()
