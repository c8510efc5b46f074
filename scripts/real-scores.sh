#!/usr/bin/env bash
# Real-scan scores of a trained checkpoint, in one command: `panoster infer` on a SemanticKITTI folder
# (default: the shared sample's sequence 00) without and with --post, then `panoster eval` on the scans that
# have labels (the unlabeled ones are skipped and counted by eval).
#
#   scripts/real-scores.sh RUN/best.safetensors [DATA] [SPLIT]
#
# Prints one line per mode: mIoU over the 19 classes, mIoU over the classes present in the ground truth, car
# IoU, car RQ with its TP/FP/FN, PQ (over the 19 classes, absent ones 0), PQ over the classes present, PQ_th
# and PQ_st; leaves the predictions and the scores (raw.json, post.json) in
# $OUT (default: the checkpoint's folder/real-scores). PANOSTER (default target/release/panoster) and THREADS
# (default 1: results do not depend on it) can be set in the environment.
set -euo pipefail
ckpt=${1:?usage: scripts/real-scores.sh CHECKPOINT [DATA] [SPLIT]}
data=${2:-${PANOSTER_SAMPLE_DATA:-../shared/data/semantickitti-sample}}
split=${3:-00}
bin=${PANOSTER:-target/release/panoster}
threads=${THREADS:-1}
out=${OUT:-$(dirname "$ckpt")/real-scores}
[ -f "$ckpt" ] || { echo "real-scores: no checkpoint $ckpt" >&2; exit 2; }
[ -d "$data/sequences" ] || { echo "real-scores: $data has no sequences/ folder" >&2; exit 2; }
mkdir -p "$out"
for mode in raw post; do
  flag=(); [ "$mode" = post ] && flag=(--post)
  "$bin" infer --checkpoint "$ckpt" --data "$data" --split "$split" --out "$out/$mode" --threads "$threads" \
    "${flag[@]}" > "$out/$mode-infer.log" 2>&1 || { cat "$out/$mode-infer.log" >&2; exit 1; }
  "$bin" eval --dataset "$data" --predictions "$out/$mode" --split "$split" --threads "$threads" \
    --json "$out/$mode.json" > "$out/$mode-eval.txt" 2>&1 || { cat "$out/$mode-eval.txt" >&2; exit 1; }
  python3 - "$out/$mode.json" "$mode" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
car = s["per_class"]["car"]
present = [c["pq"] for c in s["per_class"].values() if c["gt_points"] > 0]
print(f"{sys.argv[2]:<5} mIoU19 {s['miou']:.3f}  mIoU_present {s['miou_present']:.3f}  car IoU {car['iou']:.3f}"
      f"  car RQ {car['rq']:.3f} (TP {car['tp']} FP {car['fp']} FN {car['fn']})  PQ {s['pq']:.3f}"
      f"  PQ_present {sum(present) / max(len(present), 1):.3f}  PQ_th {s['pq_th']:.3f}  PQ_st {s['pq_st']:.3f}")
PY
done
echo "scores and predictions in $out"
