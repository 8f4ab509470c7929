#!/usr/bin/env python3
"""numpy reference of ultralytics' ap_per_class / compute_ap, written from the
spec (yolov8.md §9). Usage: ap_ref.py OUT_DIR. Writes a fixed random case
(tp [N,10] as float, conf, pred_cls, target_cls) and the expected per-class AP
[nc,10], P, R (at the best smoothed mean F1), mAP50, mAP50-95."""
import os
import sys

import numpy as np


def compute_ap(recall, precision):
    mrec = np.concatenate(([0.0], recall, [1.0]))
    mpre = np.concatenate(([1.0], precision, [0.0]))
    mpre = np.flip(np.maximum.accumulate(np.flip(mpre)))
    x = np.linspace(0, 1, 101)
    return np.trapz(np.interp(x, mrec, mpre), x)


def smooth(y, f=0.05):
    nf = round(len(y) * f * 2) // 2 + 1
    p = np.ones(nf // 2)
    yp = np.concatenate((p * y[0], y, p * y[-1]), 0)
    return np.convolve(yp, np.ones(nf) / nf, mode="valid")


def ap_per_class(tp, conf, pred_cls, target_cls, eps=1e-16):
    i = np.argsort(-conf, kind="stable")
    tp, conf, pred_cls = tp[i], conf[i], pred_cls[i]
    unique_classes, nt = np.unique(target_cls, return_counts=True)
    nc = unique_classes.shape[0]
    x = np.linspace(0, 1, 1000)
    ap, p, r = np.zeros((nc, tp.shape[1])), np.zeros((nc, 1000)), np.zeros((nc, 1000))
    for ci, c in enumerate(unique_classes):
        i = pred_cls == c
        n_l = nt[ci]
        n_p = i.sum()
        if n_p == 0 or n_l == 0:
            continue
        fpc = (1 - tp[i]).cumsum(0)
        tpc = tp[i].cumsum(0)
        recall = tpc / (n_l + eps)
        r[ci] = np.interp(-x, -conf[i], recall[:, 0], left=0)
        precision = tpc / (tpc + fpc)
        p[ci] = np.interp(-x, -conf[i], precision[:, 0], left=1)
        for j in range(tp.shape[1]):
            ap[ci, j] = compute_ap(recall[:, j], precision[:, j])
    f1 = 2 * p * r / (p + r + eps)
    i = smooth(f1.mean(0), 0.1).argmax()
    return ap, p[:, i], r[:, i], unique_classes


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    rng = np.random.default_rng(5)
    n = 200
    conf = rng.permutation(n).astype(np.float64) / n + 0.001  # distinct confidences
    pred_cls = rng.integers(0, 6, n)
    target_cls = rng.integers(0, 5, 90)                         # class 5 has predictions but no labels
    # TP flags that are monotone over thresholds (a TP at a strict tau is one at looser ones).
    best = rng.uniform(0.3, 1.0, n)
    thr = 0.5 + 0.05 * np.arange(10)
    tp = (best[:, None] >= thr[None, :]).astype(np.float64)
    tp[rng.uniform(size=n) < 0.3] = 0
    ap, p, r, classes = ap_per_class(tp, conf, pred_cls, target_cls)
    np.save(os.path.join(out, "tp.npy"), tp)
    np.save(os.path.join(out, "conf.npy"), conf)
    np.save(os.path.join(out, "pred_cls.npy"), pred_cls.astype(np.float64))
    np.save(os.path.join(out, "target_cls.npy"), target_cls.astype(np.float64))
    np.save(os.path.join(out, "ap.npy"), ap)
    np.save(os.path.join(out, "p.npy"), p)
    np.save(os.path.join(out, "r.npy"), r)
    np.save(os.path.join(out, "classes.npy"), classes.astype(np.float64))


if __name__ == "__main__":
    main()
