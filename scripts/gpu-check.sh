#!/usr/bin/env bash
# The GPU check, run on a GPU machine that has the CUDA libraries (e.g. through PyTorch's wheels) but no
# Rust toolchain, from the bundle that scripts/build-gpu-bundle.sh made on a CPU machine:
#   1. the GPU tests (gradient checks and f32-vs-f64 on cuBLAS, GPU vs CPU results);
#   2. `panoster bench` on cuda and on the CPU: matmul 80,000 x 960 x 64, KPConv forward+backward,
#      a `paper` training step; PyTorch's cuBLAS on the same GEMMs;
#   3. a short table of it all.
set -uo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
cd "$here"
py="${PYTHON:-python3}"
# Let dlopen find the CUDA runtime and cuBLAS that PyTorch's wheels ship, if the system has none.
libdirs=$("$py" - <<'PY' 2>/dev/null
import os, importlib
for mod in ("nvidia.cuda_runtime", "nvidia.cublas"):
    try:
        m = importlib.import_module(mod); print(os.path.join(list(m.__path__)[0], "lib"))
    except Exception:
        pass
PY
)
for d in $libdirs; do LD_LIBRARY_PATH="$d:${LD_LIBRARY_PATH:-}"; done
export LD_LIBRARY_PATH="${LD_LIBRARY_PATH:-}"
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader 2>/dev/null || echo "(nvidia-smi not found)"

echo "== GPU tests"
./autograd-cuda-tests --ignored --test-threads 1; tests_rc=$?

echo "== benchmarks"
threads=$(nproc)
./panoster bench matmul kpconv train-step-paper --device cuda --repeat 5 --json bench-cuda.json; cuda_rc=$?
./panoster bench matmul kpconv train-step-paper --device cpu --threads "$threads" --repeat 3 --json bench-cpu.json; cpu_rc=$?
"$py" torch_gemm.py > torch-gemm.json; torch_rc=$?

echo "== table"
"$py" - <<'PY'
import json, os
def load(p):
    try:
        return json.load(open(p))
    except Exception:
        return []
cuda, cpu = load("bench-cuda.json"), load("bench-cpu.json")
torch = []
try:
    torch = json.loads(open("torch-gemm.json").read().strip().splitlines()[-1])
except Exception:
    pass
def key(r):
    p = r.get("params", {})
    return (r["op"], p.get("what", ""), p.get("m"), p.get("n"), p.get("k"), p.get("cin"))
cpu_by = {key(r): r for r in cpu}
print(f"{'op':<22} {'what':<14} {'cuda s':>10} {'cpu s':>10} {'speed-up':>9} {'GFLOP/s cuda':>13}")
for r in cuda:
    c = cpu_by.get(key(r))
    su = c["median_s"] / r["median_s"] if c else float("nan")
    g = r.get("gflops")
    print(f"{r['op']:<22} {r.get('params', {}).get('what', ''):<14} {r['median_s']:>10.4f} {(c or {}).get('median_s', float('nan')):>10.4f} {su:>9.1f} {(g or 0):>13.1f}")
for t in torch:
    ours = [r for r in cuda if r["op"] == "matmul" and r["params"].get("what") == t["what"] and r["params"].get("k") == t["k"]]
    ratio = (ours[0]["median_s"] / t["median_s"]) if ours else float("nan")
    print(f"{'torch cuBLAS':<22} {t['what']:<14} {t['median_s']:>10.4f} {'':>10} {'':>9} {t['gflops']:>13.1f}   ours/torch time {ratio:.2f}x")
PY
echo "exit codes: tests $tests_rc, bench cuda $cuda_rc, bench cpu $cpu_rc, torch $torch_rc"
[ $tests_rc -eq 0 ] && [ $cuda_rc -eq 0 ]
