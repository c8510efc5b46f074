#!/usr/bin/env bash
# The near-frame split of the fine-tune rows in docs/results.md, as symlinks into the shared sample: its
# labelled frames 000000-000001 as training sequence 00 and frame 000002 as validation sequence 08.
#
#   scripts/near-frame-split.sh OUT_DIR [SAMPLE_DIR]
#
# Then: panoster train --preset tiny-real --init-from RUN/best.safetensors --data OUT_DIR, and
# scripts/fine-tune-scores.sh FINE_TUNE/last.safetensors OUT_DIR 08.
set -euo pipefail
out=${1:?usage: scripts/near-frame-split.sh OUT_DIR [SAMPLE_DIR]}
sample=${2:-${PANOSTER_SAMPLE_DATA:-../shared/data/semantickitti-sample}}
[ -d "$sample/sequences/00" ] || { echo "near-frame-split: $sample has no sequences/00" >&2; exit 2; }
src=$(cd "$sample/sequences/00" && pwd)
for f in 000000 000001 000002; do
  [ -f "$src/labels/$f.label" ] || { echo "near-frame-split: no $src/labels/$f.label" >&2; exit 2; }
done
mkdir -p "$out"/sequences/{00,08}/{velodyne,labels}
for f in 000000 000001; do
  ln -sfn "$src/velodyne/$f.bin" "$out/sequences/00/velodyne/$f.bin"
  ln -sfn "$src/labels/$f.label" "$out/sequences/00/labels/$f.label"
done
ln -sfn "$src/velodyne/000002.bin" "$out/sequences/08/velodyne/000000.bin"
ln -sfn "$src/labels/000002.label" "$out/sequences/08/labels/000000.label"
echo "near-frame split in $out: training 00 (frames 000000-000001), validation 08 (frame 000002)"
