#!/usr/bin/env bash
# Builds, on a CPU machine with Rust, everything scripts/gpu-check.sh runs on a GPU machine without Rust:
# the panoster binary with the `cuda` feature and the GPU test executables, copied into gpu-bundle/.
set -euo pipefail
cd "$(dirname "$0")/.."
out=gpu-bundle
rm -rf "$out" && mkdir -p "$out"
cargo build --release --features cuda
cp target/release/panoster "$out/panoster"
# Test executables: ask cargo where it put them.
cargo test --release --features cuda -p autograd --test cuda_backend --no-run --message-format=json 2>/dev/null |
  python3 -c '
import json, shutil, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["target"]["name"] == "cuda_backend":
        shutil.copy(m["executable"], sys.argv[1] + "/autograd-cuda-tests")
' "$out"
cp scripts/gpu-check.sh scripts/torch_gemm.py "$out/"
ls -l "$out"
echo "bundle ready: copy $out/ to the GPU machine and run: bash $out/gpu-check.sh"
