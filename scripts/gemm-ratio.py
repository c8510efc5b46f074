#!/usr/bin/env python3
"""Ours against a reference over the products both timed: `panoster bench matmul linear-gemm --json OURS`
beside `scripts/numpy_gemm.py [--torch] --json REF`.

    python3 scripts/gemm-ratio.py OURS.json REF.json

Prints the geometric mean and range of reference time / our time (above 1: ours faster), the summed-time
ratio, our best product in GFLOP/s and the three KPConv weight products at C = 64 side by side."""
import json, math, sys

if len(sys.argv) != 3:
    sys.exit(__doc__)
ours = {}
for r in json.load(open(sys.argv[1])):
    p = r["params"]
    ours[(p["m"], p["n"], p["k"], p["what"])] = r["median_s"]
ref = {(r["m"], r["n"], r["k"], r["what"]): r["median_s"] for r in json.load(open(sys.argv[2]))}
both = [k for k in ref if k in ours]
if not both:
    sys.exit(f"no product of {sys.argv[2]} is in {sys.argv[1]}")
ratios = [ref[k] / ours[k] for k in both]
gflops = lambda k, s: 2 * k[0] * k[1] * k[2] / s / 1e9
print(f"{len(both)} products: reference / ours time, geometric mean {math.exp(sum(map(math.log, ratios)) / len(ratios)):.2f} "
      f"(range {min(ratios):.2f}-{max(ratios):.2f}), summed {sum(ref[k] for k in both) / sum(ours[k] for k in both):.2f}; "
      f"our best product {max(gflops(k, ours[k]) for k in both):.0f} GFLOP/s")
for k in [(80000, 64, 960, "y = A W"), (960, 64, 80000, "dW = A^T dY"), (80000, 960, 64, "dA = dY W^T")]:
    if k in both:
        print(f"  KPConv layer {k[3]:<12} {k[0]}x{k[1]}x{k[2]}: ours {gflops(k, ours[k]):.0f}, reference {gflops(k, ref[k]):.0f} GFLOP/s")
