#!/usr/bin/env python3
"""What a range image of H x W can carry back to the points: every point takes the ground-truth label of
the point that wins its pixel (the closest, as `train/src/range/projection.rs` projects them: the HDL-64E's
+3 / -25 degree field of view). Scoring the written labels with `panoster eval` bounds what PanosterS can
reach at that image size with the plain pixel-to-point transfer (its kNN vote can only do better).

    scripts/range-image-ceiling.py DATASET_ROOT OUT H W [SEQUENCE]      # needs numpy
    panoster eval --dataset DATASET_ROOT --predictions OUT --split SEQUENCE

SEQUENCE defaults to 08; OUT gets OUT/sequences/SEQUENCE/predictions/NNNNNN.label.
"""
import glob
import os
import sys

import numpy as np

FOV_UP, FOV_DOWN = np.radians(3.0), np.radians(-25.0)


def pixel_labels(xyz, labels, h, w):
    """The label of the winner of each point's pixel."""
    r = np.linalg.norm(xyz, axis=1)
    pitch = np.arcsin(np.clip(np.divide(xyz[:, 2], r, out=np.zeros_like(r), where=r > 0), -1, 1))
    yaw = np.arctan2(xyz[:, 1], xyz[:, 0])
    fov = FOV_UP + abs(FOV_DOWN)
    u = np.clip(np.floor(0.5 * (1 - yaw / np.pi) * w), 0, w - 1).astype(np.int64)
    v = np.clip(np.floor((1 - (pitch + abs(FOV_DOWN)) / fov) * h), 0, h - 1).astype(np.int64)
    pixel = v * w + u
    winner = np.full(h * w, -1, np.int64)
    order = np.argsort(-r, kind="stable")  # decreasing range: the closest point is written last and wins
    winner[pixel[order]] = order
    return labels[winner[pixel]]


def main():
    if len(sys.argv) < 5:
        sys.exit(__doc__)
    root, out, h, w = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    seq = sys.argv[5] if len(sys.argv) > 5 else "08"
    # The scans that have labels (unlabelled ones are skipped, as eval skips them).
    scans = [f for f in sorted(glob.glob(f"{root}/sequences/{seq}/velodyne/*.bin"))
             if os.path.exists(f.replace("/velodyne/", "/labels/")[:-4] + ".label")]
    if not scans:
        sys.exit(f"{root}/sequences/{seq}: no labelled scans")
    dest = f"{out}/sequences/{seq}/predictions"
    os.makedirs(dest, exist_ok=True)
    for f in scans:
        xyz = np.fromfile(f, np.float32).reshape(-1, 4)[:, :3].astype(np.float64)
        lf = f.replace("/velodyne/", "/labels/")[:-4] + ".label"
        labels = np.fromfile(lf, np.uint32)
        if len(labels) != len(xyz):
            sys.exit(f"{lf}: {len(labels)} labels for {len(xyz)} points")
        name = os.path.basename(lf)
        pixel_labels(xyz, labels, h, w).astype(np.uint32).tofile(f"{dest}/{name}.tmp")
        os.replace(f"{dest}/{name}.tmp", f"{dest}/{name}")
    print(f"{len(scans)} scans at {h} x {w} -> {dest}")


if __name__ == "__main__":
    main()
