#!/usr/bin/env python3
"""How many thing objects could keep an instance id of their own if the id were a fixed function of where
the object's centre is (a partition of the ground plane into cells, the same in every scan)?

An instance head whose input is translation-equivariant features plus the point's coordinates can only
give two alike objects different ids through their positions, so this bounds what such a head can reach
(docs/clustering.md). Objects: thing segments with at least 50 points (the scorer's minimum),
centre = mean of their points. An object is "alone" when no other object's centre falls in its cell.
Partitions: square grids and polar cells under a random yaw per scan (what the training's full-turn
augmentation shows the head), and x-bins by left/right/centre bands in the sensor's frame (no yaw).

    scripts/id-partition-ceiling.py DATASET_ROOT [SEQUENCE]      # needs numpy
"""
import glob
import sys

import numpy as np

THING = {10, 11, 13, 15, 18, 20, 30, 31, 32, 252, 253, 254, 255, 256, 257, 258, 259}


def centres(root, seq):
    scans = []
    for f in sorted(glob.glob(f"{root}/sequences/{seq}/labels/*.label")):
        g = np.fromfile(f, np.uint32)
        pts = np.fromfile(f.replace("labels", "velodyne").replace(".label", ".bin"), np.float32).reshape(-1, 4)
        if len(pts) != len(g):
            sys.exit(f"{f}: {len(g)} labels for {len(pts)} points")
        sem, inst = g & 0xFFFF, g >> 16
        keys = np.unique(g[np.isin(sem, list(THING)) & (inst > 0)])
        c = [pts[g == k, :2].mean(0) for k in keys if (g == k).sum() >= 50]
        scans.append(np.array(c).reshape(-1, 2))
    return scans


def alone_share(scans, cell, yaw):
    alone = 0
    for c, a in zip(scans, yaw):
        if len(c) == 0:
            continue
        rot = c @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
        ids = [cell(p) for p in rot]
        _, inv, cnt = np.unique(np.array(ids), axis=0, return_inverse=True, return_counts=True)
        alone += int((cnt[inv.ravel()] == 1).sum())
    return alone / max(1, sum(len(c) for c in scans))


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    root, seq = sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else "08"
    scans = centres(root, seq)
    n = sum(len(c) for c in scans)
    if n < 2:
        sys.exit(f"{root}/sequences/{seq}: {n} thing objects of >= 50 points, too few to compare")
    near = np.concatenate([np.sort(np.linalg.norm(c[:, None] - c[None], axis=2) + 1e9 * np.eye(len(c)), 1)[:, 0]
                           for c in scans if len(c) > 1])
    print(f"{len(scans)} scans, {n} thing objects (>= 50 points), {n / len(scans):.1f} per scan")
    print("distance to the nearest other object's centre, m (10/25/50/75%):", np.percentile(near, [10, 25, 50, 75]).round(1))
    rng = np.random.default_rng(0)
    draws = [rng.uniform(0, 2 * np.pi, len(scans)) for _ in range(20)]
    rows = []
    for a in (6, 8, 10):
        cell = lambda p, a=a: (int(np.floor(p[0] / a)), int(np.floor(p[1] / a)))
        rows.append((f"random yaw, square cells of {a} m ({int(np.pi * 35 ** 2 / a ** 2)} within 35 m)",
                     np.mean([alone_share(scans, cell, d) for d in draws])))
    for sectors, edges in ((12, [0, 8, 14, 20, 28, 1e9]), (15, [0, 8, 15, 25, 1e9])):
        cell = lambda p, s=sectors, e=edges: (int((np.arctan2(p[1], p[0]) + np.pi) / (2 * np.pi) * s) % s,
                                              int(np.searchsorted(e, np.hypot(*p))))
        rows.append((f"random yaw, polar {sectors} sectors x {len(edges) - 1} rings",
                     np.mean([alone_share(scans, cell, d) for d in draws])))
    for ax, bands in ((3, [-1e9, 0, 1e9]), (4, [-1e9, -2, 2, 1e9]), (4, [-1e9, -8, 0, 8, 1e9])):
        cell = lambda p, ax=ax, b=bands: (int(np.floor(p[0] / ax)), int(np.searchsorted(b, p[1])))
        rows.append((f"sensor frame, x bins of {ax} m x {len(bands) - 1} y bands ({int(70 / ax) * (len(bands) - 1)} "
                     "within |x| < 35 m)", alone_share(scans, cell, np.zeros(len(scans)))))
    for name, share in rows:
        print(f"{share:5.2f} alone  {name}")


if __name__ == "__main__":
    main()
