#!/usr/bin/env bash
# One round of the speed race against PyTorch, each entry of ours at every kernel level this CPU runs beside
# its PyTorch anchor in the same round, with the FMA probe first to show how busy the host is. Run it two or
# three times and report the spread (docs/performance.md says why: these hosts are shared).
#
#   scripts/speed-race.sh CHECKPOINT [LEVELS]     e.g. scripts/speed-race.sh runs/tiny-*/best.safetensors "avx512 avx2"
#
# CHECKPOINT is a `tiny` checkpoint for `infer-real`. Needs the PyTorch venv of ../shared/bench/setup_torch.sh
# ($VENV, default ~/.cache/panoster-bench/venv-torch) and ../shared. Prints, per entry, our bench lines (the
# JSON parameters left out) and PyTorch's: the paper network's logits and labels against PyTorch's inference,
# `tiny` end to end on the six sample scans, a KPConv layer on PyTorch's own inputs, PanosterS forward and
# step, the paper training step. Nothing else should run meanwhile.
#
# TORCH_ISA=avx2 holds PyTorch to AVX2 (its own kernels, oneDNN and MKL), so that on an AVX-512 host our avx2
# level races a PyTorch of the same instruction set, as on an AVX2 host; unset, PyTorch takes its best.
set -uo pipefail
ckpt=${1:?usage: scripts/speed-race.sh CHECKPOINT [LEVELS]}
shared=${SHARED:-../shared}
data=$shared/data/semantickitti-sample
py=${VENV:-$HOME/.cache/panoster-bench/venv-torch}/bin/python
bin=${PANOSTER:-target/release/panoster}
inputs=${INPUTS:-target/speed-race-inputs}
levels=${2:-$($bin bench --list 2>&1 | sed -n '1s/.*this CPU runs \(.*\))$/\1/p' | tr -d , | sed "s/portable //")}
[ -f "$ckpt" ] || { echo "speed-race: no checkpoint $ckpt" >&2; exit 2; }
[ -x "$py" ] || { echo "speed-race: no PyTorch venv at $py (bash $shared/bench/setup_torch.sh)" >&2; exit 2; }
case ${TORCH_ISA:-} in
  "") ;;
  avx2) export ATEN_CPU_CAPABILITY=avx2 DNNL_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2 ;;
  *) echo "speed-race: TORCH_ISA is avx2 or unset, not '$TORCH_ISA'" >&2; exit 2 ;;
esac
echo "PyTorch's instruction set: $("$py" -c 'import torch; print(torch.backends.cpu.get_cpu_capability())')${TORCH_ISA:+ (TORCH_ISA=$TORCH_ISA)}"
ours() { # LEVEL ENTRY... : our bench lines without their JSON parameters
  local level=$1; shift
  PANOSTER_CPU=$level "$bin" bench "$@" --threads 2 2>&1 | grep -E "^[a-z0-9-]+ +(\{|step)" | sed -E 's/\{.*\}//'
}
probe=$(mktemp -d)
cc -O2 -mavx2 -mfma -o "$probe/fma_peak" "$shared/bench/fma_peak.c" && "$probe/fma_peak" 2 | tail -n 2
echo "levels: $levels"
for l in $levels; do echo "ours $l:"; ours "$l" forward-paper predict-paper --repeat 3 --data "$data"; done
echo "PyTorch inference:"; "$py" "$shared/bench/panoster_torch_ref.py" --mode infer --threads 2 --repeat 2 2>&1 | grep "inference:"
for l in $levels; do
  echo "ours $l:"; PANOSTER_CHECKPOINT=$ckpt PANOSTER_CPU=$l "$bin" bench infer-real --threads 2 --repeat 5 --data "$data" 2>&1 \
    | grep -oE '"scan_ms_per_stage":\{[^}]*\}|[0-9.]+ scans/s'
done
echo "PyTorch KPConv (its inputs saved to $inputs):"
"$py" "$shared/bench/kpconv_torch_bench.py" --threads 2 --n 80000 --cin 64 --no-gemm --no-machine --no-stages \
  --repeat 3 --save-inputs "$inputs" 2>&1 | grep -E "^N=80000"
for l in $levels; do
  echo "ours $l (real scan C=64, PyTorch's inputs C=64, real C=128, PyTorch's C=128):"
  PANOSTER_TORCH_INPUTS=$inputs/cloud_N80000_H25.npz ours "$l" kpconv-fwd-bwd --repeat 5
done
for l in $levels; do echo "ours $l:"; ours "$l" forward-salsanext train-step-salsanext --repeat 3; done
echo "PyTorch PanosterS:"; "$py" scripts/salsanext_torch_bench.py --threads 2 --repeat 3 2>&1 | grep -E '"op": "(forward|train-step)-salsanext"'
for l in $levels; do echo "ours $l:"; ours "$l" train-step-paper --repeat 2 --data "$data"; done
echo "PyTorch training step:"; "$py" "$shared/bench/panoster_torch_ref.py" --mode train --threads 2 --repeat 2 2>&1 | grep "train step:"
rm -rf "$probe"
