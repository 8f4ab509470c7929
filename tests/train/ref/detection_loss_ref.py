#!/usr/bin/env python3
"""Independent PyTorch reference of YOLOv8's detection loss, written from
the project spec (shared/spec/yolov8.md §4-5), not from ultralytics code.

Usage: detection_loss_ref.py OUT_DIR
For each case it writes, under OUT_DIR/<case>/: map{0,1,2}.npy (the raw head
maps, float64), targets.npy (rows batch_index, cls, cx, cy, w, h), meta.npy
(nc), expect.npy ([box, cls, dfl, total, num_fg]) and grad{0,1,2}.npy (d total / d map).
"""
import math
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F

torch.set_default_dtype(torch.float64)
REG_MAX = 16
STRIDES = (8, 16, 32)


def ciou(b1, b2, eps=1e-7):
    x1, y1, x2, y2 = b1.unbind(-1)
    u1, v1, u2, v2 = b2.unbind(-1)
    w1, h1 = x2 - x1, y2 - y1 + eps
    w2, h2 = u2 - u1, v2 - v1 + eps
    inter = (torch.minimum(x2, u2) - torch.maximum(x1, u1)).clamp(0) * \
            (torch.minimum(y2, v2) - torch.maximum(y1, v1)).clamp(0)
    union = w1 * h1 + w2 * h2 - inter + eps
    iou = inter / union
    cw = torch.maximum(x2, u2) - torch.minimum(x1, u1)
    ch = torch.maximum(y2, v2) - torch.minimum(y1, v1)
    c2 = cw ** 2 + ch ** 2 + eps
    rho2 = ((u1 + u2 - x1 - x2) ** 2 + (v1 + v2 - y1 - y2) ** 2) / 4
    v = (4 / math.pi ** 2) * (torch.atan(w2 / h2) - torch.atan(w1 / h1)) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (rho2 / c2 + v * alpha)


@torch.no_grad()
def assign(scores, pboxes, anchors, labels, gtb, valid, topk=10, alpha=0.5, beta=6.0, eps=1e-9):
    """TaskAlignedAssigner for one image (pixels)."""
    A, nc = scores.shape
    M = labels.shape[0]
    if M == 0:
        return torch.zeros(A, 4), torch.zeros(A, nc), torch.zeros(A, dtype=torch.bool)
    d = torch.stack([anchors[None, :, 0] - gtb[:, None, 0], anchors[None, :, 1] - gtb[:, None, 1],
                     gtb[:, None, 2] - anchors[None, :, 0], gtb[:, None, 3] - anchors[None, :, 1]], -1).amin(-1)
    in_gt = (d > eps) & valid[:, None]
    ov = torch.zeros(M, A)
    ov[in_gt] = ciou(gtb[:, None, :].expand(M, A, 4)[in_gt], pboxes[None].expand(M, A, 4)[in_gt]).clamp(min=0)
    sc = scores[:, labels].T
    metric = torch.where(in_gt, sc.pow(alpha) * ov.pow(beta), torch.zeros(()))
    pos = torch.zeros(M, A, dtype=torch.bool)
    for j in range(M):
        if not valid[j]:
            continue
        order = torch.sort(-metric[j], stable=True).indices[:topk]
        pos[j, order] = True
    pos &= in_gt
    claims = pos.sum(0)
    multi = claims > 1
    if multi.any():
        owner = ov.argmax(0)
        onehot = F.one_hot(owner, M).T.bool()
        pos[:, multi] = onehot[:, multi]
    fg = pos.any(0)
    gt_idx = pos.double().argmax(0)
    tlab = labels[gt_idx].clamp(min=0)
    tbox = gtb[gt_idx]
    ts = F.one_hot(tlab, nc).double() * fg[:, None]
    am = metric * pos
    pam = am.amax(-1, keepdim=True)
    pov = (ov * pos).amax(-1, keepdim=True)
    norm = (am * pov / (pam + eps)).amax(0)
    return tbox, ts * norm[:, None], fg


def loss(maps, targets, nc):
    B = maps[0].shape[0]
    no = 4 * REG_MAX + nc
    pred = torch.cat([m.reshape(B, no, -1) for m in maps], 2).permute(0, 2, 1)
    pdist, pscores = pred.split((4 * REG_MAX, nc), 2)
    anchors, st = [], []
    for m, s in zip(maps, STRIDES):
        H, W = m.shape[2:]
        yy, xx = torch.meshgrid(torch.arange(H) + 0.5, torch.arange(W) + 0.5, indexing="ij")
        anchors.append(torch.stack([xx, yy], -1).reshape(-1, 2))
        st.append(torch.full((H * W, 1), float(s)))
    anchors, st = torch.cat(anchors), torch.cat(st)
    img_h, img_w = maps[0].shape[2] * STRIDES[0], maps[0].shape[3] * STRIDES[0]
    A = anchors.shape[0]
    proj = torch.arange(REG_MAX, dtype=torch.float64)
    dist = pdist.reshape(B, A, 4, REG_MAX).softmax(3) @ proj
    pb = torch.cat([anchors - dist[..., :2], anchors + dist[..., 2:]], -1)
    tboxes, tscores, fgs = [], [], []
    for b in range(B):
        rows = targets[targets[:, 0] == b]
        labels = rows[:, 1].long()
        xywh = rows[:, 2:6] * torch.tensor([img_w, img_h, img_w, img_h])
        gtb = torch.cat([xywh[:, :2] - xywh[:, 2:] / 2, xywh[:, :2] + xywh[:, 2:] / 2], -1)
        M = max(int((targets[:, 0] == i).sum()) for i in range(B))
        pad = M - rows.shape[0]
        labels = torch.cat([labels, torch.zeros(pad, dtype=torch.long)])
        gtb = torch.cat([gtb, torch.zeros(pad, 4)])
        valid = gtb.sum(-1) > 0
        tb, ts, fg = assign(pscores[b].detach().sigmoid(), pb[b].detach() * st, anchors * st, labels, gtb, valid)
        tboxes.append(tb)
        tscores.append(ts)
        fgs.append(fg)
    tb, ts, fg = torch.stack(tboxes), torch.stack(tscores), torch.stack(fgs)
    S = max(ts.sum().item(), 1.0)
    lcls = F.binary_cross_entropy_with_logits(pscores, ts, reduction="sum") / S
    lbox = torch.zeros(())
    ldfl = torch.zeros(())
    if fg.any():
        tb = tb / st
        weight = ts.sum(-1)[fg]
        lbox = ((1.0 - ciou(pb[fg], tb[fg])) * weight).sum() / S
        anc = anchors[None].expand(B, A, 2)
        ltrb = torch.cat([anc - tb[..., :2], tb[..., 2:] - anc], -1).clamp(0, REG_MAX - 1 - 0.01)[fg]
        tl = ltrb.long()
        tr = tl + 1
        wl = tr - ltrb
        wr = 1 - wl
        logits = pdist[fg].reshape(-1, REG_MAX)
        dfl = (F.cross_entropy(logits, tl.view(-1), reduction="none").view(tl.shape) * wl +
               F.cross_entropy(logits, tr.view(-1), reduction="none").view(tl.shape) * wr).mean(-1)
        ldfl = (dfl * weight).sum() / S
    total = (7.5 * lbox + 0.5 * lcls + 1.5 * ldfl) * B
    return total, 7.5 * lbox.item(), 0.5 * lcls.item(), 1.5 * ldfl.item(), int(fg.sum())


def make_case(out, name, B, H, W, nc, boxes, seed):
    g = torch.Generator().manual_seed(seed)
    maps = []
    for s in STRIDES:
        m = torch.randn(B, 4 * REG_MAX + nc, H // s, W // s, generator=g)
        m[:, 4 * REG_MAX:] -= 2.0
        maps.append(m.requires_grad_())
    targets = torch.tensor(boxes, dtype=torch.float64).reshape(-1, 6)
    total, box, cls, dfl, nfg = loss(maps, targets, nc)
    total.backward()
    d = os.path.join(out, name)
    os.makedirs(d, exist_ok=True)
    for i, m in enumerate(maps):
        np.save(os.path.join(d, f"map{i}.npy"), m.detach().numpy())
        np.save(os.path.join(d, f"grad{i}.npy"), m.grad.numpy())
    np.save(os.path.join(d, "targets.npy"), targets.numpy())
    np.save(os.path.join(d, "meta.npy"), np.array([nc], dtype=np.float64))
    np.save(os.path.join(d, "expect.npy"), np.array([box, cls, dfl, total.item(), nfg], dtype=np.float64))


def random_boxes(g, b, n, nc, lo=0.05, hi=0.5):
    rows = []
    for _ in range(n):
        w, h = (lo + (hi - lo) * torch.rand(2, generator=g)).tolist()
        cx = w / 2 + (1 - w) * torch.rand(1, generator=g).item()
        cy = h / 2 + (1 - h) * torch.rand(1, generator=g).item()
        rows.append([b, int(torch.randint(nc, (1,), generator=g)), cx, cy, w, h])
    return rows


def main():
    out = sys.argv[1]
    g = torch.Generator().manual_seed(7)
    # A few medium boxes in image 0, none in image 1.
    make_case(out, "basic", 2, 64, 96, 5, random_boxes(g, 0, 3, 5, 0.2, 0.6), 1)
    # Many boxes, tiny boxes, boxes touching the border.
    many = random_boxes(g, 0, 20, 5, 0.05, 0.4) + random_boxes(g, 1, 2, 5)
    many += [[1, 2, 0.01, 0.5, 0.02, 0.02],      # tiny, at the left border
             [1, 3, 0.9, 0.9, 0.2, 0.2],         # touching the bottom-right corner
             [0, 4, 0.5, 0.05, 1.0, 0.1],        # full width, top edge
             [1, 0, 0.3, 0.3, 0.03, 0.05]]       # tiny
    make_case(out, "many_tiny_border", 2, 96, 96, 5, many, 2)
    # No ground truth anywhere in the batch.
    make_case(out, "empty", 1, 64, 64, 3, [], 3)
    # Three images, more classes, a larger input.
    rows = random_boxes(g, 0, 4, 12) + random_boxes(g, 1, 1, 12) + random_boxes(g, 2, 7, 12, 0.1, 0.9)
    make_case(out, "three_images", 3, 128, 160, 12, rows, 4)


if __name__ == "__main__":
    main()
