#!/usr/bin/env python3
"""numpy/OpenBLAS SGEMM at every shape of `panoster bench matmul linear-gemm`, for the side-by-side ratio.

    python3 scripts/numpy_gemm.py --threads 2 [--repeat 7] [--json out.json] [--torch]    (pip install numpy)

With --torch the same products run through PyTorch on the CPU (MKL), the venv of ../shared/bench/setup_torch.sh:
numpy's OpenBLAS may pick older kernels than the CPU has (its Haswell ones on a Zen 5).

Each 1x1 layer `y = A W` (A [rows, inner], W [inner, outer]) gives the three products the bench times:
y = A W, dW = A^T dY (A^T a transposed view, as the bench's operand) and dA = dY W^T. The shapes are
`matmul`'s KPConv layers at 80,000 points and `PAPER_LINEAR_SHAPES` of bench/src/autograd_cases.rs."""
import argparse, json, os

ap = argparse.ArgumentParser()
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--repeat", type=int, default=7)
ap.add_argument("--json")
ap.add_argument("--torch", action="store_true", help="time PyTorch's CPU products instead of numpy's")
args = ap.parse_args()
os.environ["OPENBLAS_NUM_THREADS"] = str(args.threads)
import time
import numpy as np
if args.torch:
    import torch
    torch.set_num_threads(args.threads)

MATMUL = [(80000, 960, 64), (80000, 1920, 128)]
LINEAR = [(9803, 3072, 1024), (23466, 1536, 512), (47071, 768, 256), (80000, 384, 128), (3624, 1024, 2048),
          (9803, 1024, 256), (9803, 256, 1024), (47071, 256, 64), (80000, 64, 32), (80000, 128, 19)]
rng = np.random.default_rng(0)
rows_out = []
for group, shapes in (("matmul", MATMUL), ("linear-gemm", LINEAR)):
    for rows, inner, outer in shapes:
        a = rng.standard_normal((rows, inner), dtype=np.float32)
        w = rng.standard_normal((inner, outer), dtype=np.float32)
        dy = rng.standard_normal((rows, outer), dtype=np.float32)
        if args.torch:
            a, w, dy = map(torch.from_numpy, (a, w, dy))
        for what, (m, n, k), f in (("y = A W", (rows, outer, inner), lambda: a @ w),
                                   ("dW = A^T dY", (inner, outer, rows), lambda: a.T @ dy),
                                   ("dA = dY W^T", (rows, inner, outer), lambda: dy @ w.T)):
            f()
            ts = []
            for _ in range(args.repeat):
                t = time.perf_counter(); f(); ts.append(time.perf_counter() - t)
            ts.sort()
            s = ts[len(ts) // 2]
            g = 2 * m * n * k / s / 1e9
            rows_out.append({"group": group, "what": what, "m": m, "n": n, "k": k, "median_s": s, "gflops": g,
                             "min_gflops": 2 * m * n * k / ts[-1] / 1e9, "max_gflops": 2 * m * n * k / ts[0] / 1e9,
                             "threads": args.threads})
            print(f"{group:<12} {what:<12} {m}x{n}x{k}: median {s*1e3:8.2f} ms, {g:6.1f} GFLOP/s "
                  f"(spread {rows_out[-1]['min_gflops']:.1f}-{rows_out[-1]['max_gflops']:.1f}), {args.threads} threads")
if args.json:
    with open(args.json, "w") as f:
        json.dump(rows_out, f, indent=1)
