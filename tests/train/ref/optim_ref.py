#!/usr/bin/env python3
"""torch.optim reference for our optimizers and schedule.

Usage: optim_ref.py OUT_DIR. Two parameter groups (lr 1e-2 / wd 1e-2, and
lr 2e-2 / wd 0), 6 steps with seeded gradients; the lr and wd of every step
follow the reference's warmup-cosine (warmup 3, total 6, start 1e-6) with wd
scaled like lr. Writes p0/p1 initial values, grads (steps x numel), and the
final parameters for adam, adamw and sgd (nesterov, momentum 0.9)."""
import math
import os
import sys

import numpy as np
import torch

torch.set_default_dtype(torch.float64)


def factor(k, warm=3, total=6, s=1e-6):
    return (s + (1 - s) * min(k, warm) / warm) * 0.5 * (1 + math.cos(math.pi * k / total))


def run(kind, p0, p1, grads):
    a = torch.nn.Parameter(p0.clone())
    b = torch.nn.Parameter(p1.clone())
    groups = [{"params": [a], "lr": 1e-2, "weight_decay": 1e-2}, {"params": [b], "lr": 2e-2, "weight_decay": 0.0}]
    if kind == "adam":
        opt = torch.optim.Adam(groups, betas=(0.937, 0.999), eps=1e-8, foreach=False)
    elif kind == "adamw":
        opt = torch.optim.AdamW(groups, betas=(0.937, 0.999), eps=1e-8, foreach=False)
    else:
        opt = torch.optim.SGD(groups, momentum=0.9, nesterov=True, foreach=False)
    base = [(1e-2, 1e-2), (2e-2, 0.0)]
    for k, (ga, gb) in enumerate(grads):
        f = factor(k)
        for g, (lr, wd) in zip(opt.param_groups, base):
            g["lr"] = lr * f
            g["weight_decay"] = wd * f
        a.grad = ga.clone()
        b.grad = gb.clone()
        opt.step()
    return a.detach(), b.detach()


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    g = torch.Generator().manual_seed(3)
    p0 = torch.randn(4, 3, generator=g)
    p1 = torch.randn(5, generator=g)
    grads = [(torch.randn(4, 3, generator=g), torch.randn(5, generator=g)) for _ in range(6)]
    np.save(os.path.join(out, "p0.npy"), p0.numpy())
    np.save(os.path.join(out, "p1.npy"), p1.numpy())
    np.save(os.path.join(out, "g0.npy"), torch.stack([x for x, _ in grads]).numpy())
    np.save(os.path.join(out, "g1.npy"), torch.stack([y for _, y in grads]).numpy())
    for kind in ("adam", "adamw", "sgd"):
        a, b = run(kind, p0, p1, grads)
        np.save(os.path.join(out, f"{kind}_p0.npy"), a.numpy())
        np.save(os.path.join(out, f"{kind}_p1.npy"), b.numpy())
    np.save(os.path.join(out, "factors.npy"), np.array([factor(k) for k in range(7)]))


if __name__ == "__main__":
    main()
