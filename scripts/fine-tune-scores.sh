#!/usr/bin/env bash
# The figures of a fine-tune on real scans, in one command: the real-scan scores of the checkpoint on the
# held-out split (scripts/real-scores.sh, without and with --post) and its synthetic validation (`panoster
# infer` + `panoster eval` on the built-in dataset's validation sequence, no post-processing), which says
# how much of the simulator it kept.
#
#   scripts/fine-tune-scores.sh RUN/last.safetensors REAL_DATA REAL_SPLIT [SYNTHETIC_DATA]
#
# SYNTHETIC_DATA defaults to .panoster-cache/synthetic-v5-seed0-40x40 (`[synthetic] valid_scans = 40`).
# Prints the two real-scan lines, then one synthetic line (PQ, mIoU, RQ_th, car RQ); leaves everything in
# $OUT (default: the checkpoint's folder/fine-tune-scores). PANOSTER and THREADS as in real-scores.sh.
set -euo pipefail
ckpt=${1:?usage: scripts/fine-tune-scores.sh CHECKPOINT REAL_DATA REAL_SPLIT [SYNTHETIC_DATA]}
real=${2:?usage: scripts/fine-tune-scores.sh CHECKPOINT REAL_DATA REAL_SPLIT [SYNTHETIC_DATA]}
split=${3:?usage: scripts/fine-tune-scores.sh CHECKPOINT REAL_DATA REAL_SPLIT [SYNTHETIC_DATA]}
synth=${4:-.panoster-cache/synthetic-v5-seed0-40x40}
bin=${PANOSTER:-target/release/panoster}
threads=${THREADS:-1}
out=${OUT:-$(dirname "$ckpt")/fine-tune-scores}
[ -d "$synth/sequences/08" ] || { echo "fine-tune-scores: $synth has no validation sequence 08" >&2; exit 2; }
mkdir -p "$out"
OUT="$out/real" "$(dirname "$0")/real-scores.sh" "$ckpt" "$real" "$split" | grep -v '^scores and predictions'
"$bin" infer --checkpoint "$ckpt" --data "$synth" --split valid --out "$out/synthetic" --threads "$threads" \
  > "$out/synthetic-infer.log" 2>&1 || { cat "$out/synthetic-infer.log" >&2; exit 1; }
"$bin" eval --dataset "$synth" --predictions "$out/synthetic" --split valid --threads "$threads" \
  --json "$out/synthetic.json" > "$out/synthetic-eval.txt" 2>&1 || { cat "$out/synthetic-eval.txt" >&2; exit 1; }
python3 - "$out/synthetic.json" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(f"synthetic valid: PQ {s['pq']:.3f}  mIoU {s['miou']:.3f}  RQ_th {s['rq_th']:.3f}"
      f"  car RQ {s['per_class']['car']['rq']:.3f}")
PY
