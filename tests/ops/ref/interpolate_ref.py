#!/usr/bin/env python3
"""Reference values for tests/ops/interpolate_forward_test.cpp.

Usage: interpolate_ref.py OUT_DIR

Writes, for every case below, x_<name>.npy (seeded float64 input, N,C,H,W) and
y_<name>.npy (torch 1.13 F.interpolate of x in float64), plus manifest.txt with
one line per case:  name mode align_corners OH OW scale_h scale_w
(align_corners is -1 for area; scale_* is 0 unless the case uses scale_factor,
in which case OH OW are torch's floor(in * s)).
"""
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

# (name, (N, C, H, W), (OH, OW) or None, mode, align_corners, scale_factor or None)
CASES = []
# The Translator's levels (auxft.md, Spatial Differential) and the paper's P4 variant.
CASES += [
    ("area_84_48", (2, 3, 84, 84), (48, 48), "area", None, None),
    ("bilinear_ac1_42_48", (2, 3, 42, 42), (48, 48), "bilinear", True, None),
    ("bilinear_ac0_42_48", (2, 3, 42, 42), (48, 48), "bilinear", False, None),
    ("bicubic_ac1_21_48", (2, 3, 21, 21), (48, 48), "bicubic", True, None),
    ("bicubic_ac0_21_48", (2, 3, 21, 21), (48, 48), "bicubic", False, None),
    ("bicubic_ac1_42_48", (1, 3, 42, 42), (48, 48), "bicubic", True, None),
    ("bicubic_ac0_42_48", (1, 3, 42, 42), (48, 48), "bicubic", False, None),
    # DINOv2's positional embedding (dinov2.md §4): by size, and exactly as
    # DINOv2 calls it, by scale_factor with the +0.1 offset (672 and 224 inputs).
    ("bicubic_ac0_37_48", (1, 4, 37, 37), (48, 48), "bicubic", False, None),
    ("bicubic_ac1_37_48", (1, 4, 37, 37), (48, 48), "bicubic", True, None),
    ("bicubic_sf_37_48", (1, 4, 37, 37), None, "bicubic", False, (48.1 / 37, 48.1 / 37)),
    ("bicubic_sf_37_16", (1, 4, 37, 37), None, "bicubic", False, (16.1 / 37, 16.1 / 37)),
    ("area_21_48", (1, 2, 21, 21), (48, 48), "area", None, None),
    ("area_42_48", (1, 2, 42, 42), (48, 48), "area", None, None),
    ("bilinear_ac1_84_48", (1, 2, 84, 84), (48, 48), "bilinear", True, None),
    ("bilinear_ac0_84_48", (1, 2, 84, 84), (48, 48), "bilinear", False, None),
]
# Small odd sizes: down, up, equal, 1 -> n, n -> 1, mixed axes.
SMALL = [((1, 2, 5, 7), (3, 4)), ((2, 1, 3, 3), (8, 5)), ((1, 2, 7, 7), (7, 7)),
         ((1, 1, 1, 1), (4, 4)), ((1, 2, 4, 4), (1, 1)), ((1, 1, 6, 5), (4, 9)),
         ((1, 1, 13, 11), (7, 17)), ((1, 1, 2, 9), (3, 2))]
for i, (shape, size) in enumerate(SMALL):
    CASES.append((f"area_s{i}", shape, size, "area", None, None))
    for ac in (False, True):
        for mode in ("bilinear", "bicubic"):
            CASES.append((f"{mode}_ac{int(ac)}_s{i}", shape, size, mode, ac, None))


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    lines = []
    for k, (name, shape, size, mode, ac, sf) in enumerate(CASES):
        g = torch.Generator().manual_seed(1000 + k)
        x = torch.randn(shape, generator=g, dtype=torch.float64)
        kw = {} if mode == "area" else {"align_corners": ac}
        if sf is None:
            y = F.interpolate(x, size=size, mode=mode, **kw)
        else:
            y = F.interpolate(x, scale_factor=sf, mode=mode, **kw)
        np.save(os.path.join(out, f"x_{name}.npy"), x.numpy())
        np.save(os.path.join(out, f"y_{name}.npy"), y.numpy())
        sh, sw = sf if sf is not None else (0.0, 0.0)
        lines.append(f"{name} {mode} {-1 if ac is None else int(ac)} {y.shape[2]} {y.shape[3]} "
                     f"{sh!r} {sw!r}\n")
    with open(os.path.join(out, "manifest.txt"), "w") as f:
        f.writelines(lines)


if __name__ == "__main__":
    main()
