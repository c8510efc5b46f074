#!/usr/bin/env python3
"""Why the cars that a prediction misses are missed, car by car.

For every true car of at least 50 points (the scorer's minimum) that no predicted car segment matches (IoU
> 0.5, as the scorer matches them), the cause, looked up in this order:
  not car       most of its points are predicted as another class;
  cut           its largest predicted piece holds less than half of its points;
  merged        the predicted id holding most of it also holds most of another true car;
  spills        that id also covers enough other points (small cars, other classes) to keep its IoU <= 0.5.
Merges mean the ids are too coarse a partition for neighbouring cars; cuts mean too fine a one.

    scripts/car-failures.py DATASET_ROOT PREDICTIONS_ROOT [SEQUENCE]      # needs numpy

PREDICTIONS_ROOT is what `panoster infer --out` wrote (SEQUENCE defaults to 08, the validation sequence).
"""
import glob
import sys
from collections import Counter

import numpy as np

CAR = 10  # raw label of car (the scorer keeps each raw id a segment of its own)
MIN_POINTS = 50


def causes(gt, pred):
    """Counter of the causes in one scan (and `cars`, `matched`)."""
    gi = np.where(((gt & 0xFFFF) == CAR) & (gt >> 16 > 0), (gt >> 16).astype(np.int64), -1)
    pi = np.where(((pred & 0xFFFF) == CAR) & (pred >> 16 > 0), (pred >> 16).astype(np.int64), -1)
    ids, sizes = np.unique(gi[gi >= 0], return_counts=True)
    cars = [c for c, n in zip(ids, sizes) if n >= MIN_POINTS]
    largest = {}
    for c in cars:
        q, n = np.unique(pi[gi == c], return_counts=True)
        largest[c] = (q[np.argmax(n)], n.max() / n.sum())
    out = Counter(cars=len(cars))
    for c in cars:
        mine = gi == c
        ious = [(mine & (pi == q)).sum() / (mine | (pi == q)).sum() for q in np.unique(pi[mine]) if q >= 0]
        q, share = largest[c]
        if max(ious, default=0.0) > 0.5:
            out["matched"] += 1
        elif q < 0:
            out["not car"] += 1
        elif share < 0.5:
            out["cut"] += 1
        elif any(largest[o][0] == q for o in cars if o != c):
            out["merged"] += 1
        else:
            out["spills"] += 1
    return out


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    root, preds = sys.argv[1], sys.argv[2]
    seq = sys.argv[3] if len(sys.argv) > 3 else "08"
    files = sorted(glob.glob(f"{root}/sequences/{seq}/labels/*.label"))
    if not files:
        sys.exit(f"{root}/sequences/{seq}/labels: no label files")
    total = Counter()
    for f in files:
        p = f"{preds}/sequences/{seq}/predictions/{f.rsplit('/', 1)[1]}"
        gt, pred = np.fromfile(f, np.uint32), np.fromfile(p, np.uint32)
        if len(gt) != len(pred):
            sys.exit(f"{p}: {len(pred)} labels for the {len(gt)} of {f}")
        total += causes(gt, pred)
    print(f"{len(files)} scans, {total['cars']} cars of >= {MIN_POINTS} points: " +
          ", ".join(f"{k} {total[k]}" for k in ("matched", "merged", "cut", "spills", "not car")))


if __name__ == "__main__":
    main()
