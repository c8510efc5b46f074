#!/usr/bin/env python3
"""PyTorch cuBLAS SGEMM at the KPConv weight-GEMM shapes, for scripts/gpu-check.sh (prints one JSON line)."""
import json, sys, time
import torch

res = []
for (m, k, n, what) in [(80000, 960, 64, "y = A W"), (960, 80000, 64, "dW = A^T dY"), (80000, 64, 960, "dA = dY W^T")]:
    a = torch.randn(m, k, device="cuda"); b = torch.randn(k, n, device="cuda")
    torch.backends.cuda.matmul.allow_tf32 = False
    for _ in range(3):
        a @ b
    torch.cuda.synchronize(); ts = []
    for _ in range(20):
        t = time.perf_counter(); a @ b; torch.cuda.synchronize(); ts.append(time.perf_counter() - t)
    ts.sort(); s = ts[len(ts) // 2]
    res.append({"op": "torch-matmul", "what": what, "m": m, "n": n, "k": k, "median_s": s, "gflops": 2 * m * n * k / s / 1e9})
print(json.dumps(res))
