#!/usr/bin/env python3
"""Compares two training run folders bit for bit: every tensor of `last.safetensors` (and `best.safetensors`
when both have one) byte by byte, and `metrics.jsonl` row by row with the wall-clock fields left out.

    scripts/same-bits.py RUN_A RUN_B

Exits 0 when they agree, 1 when anything differs (each difference is printed). Needs only Python 3: the
safetensors header is read by hand (8-byte little-endian length, JSON header, raw data).
"""

import json
import struct
import sys
from pathlib import Path

# Fields that measure time, not what was computed.
WALL_CLOCK = {"seconds"}


def read_safetensors(path):
    """The header (name -> dtype, shape, offsets), the metadata and the raw data of a safetensors file."""
    raw = path.read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8 : 8 + n])
    meta = header.pop("__metadata__", {})
    return header, meta, raw[8 + n :]


def compare_checkpoints(a, b):
    """Differences between two checkpoints, tensor by tensor (dtype, shape and bytes) and in metadata."""
    (ha, ma, da), (hb, mb, db) = read_safetensors(a), read_safetensors(b)
    out = []
    for name in sorted(set(ha) | set(hb)):
        if name not in ha or name not in hb:
            out.append(f"{a.name}: tensor {name} only in {'A' if name in ha else 'B'}")
            continue
        ta, tb = ha[name], hb[name]
        if (ta["dtype"], ta["shape"]) != (tb["dtype"], tb["shape"]):
            out.append(f"{a.name}: tensor {name}: {ta['dtype']} {ta['shape']} vs {tb['dtype']} {tb['shape']}")
            continue
        (sa, ea), (sb, eb) = ta["data_offsets"], tb["data_offsets"]
        if da[sa:ea] != db[sb:eb]:
            out.append(f"{a.name}: tensor {name}: bytes differ")
    for key in sorted(set(ma) | set(mb)):
        if ma.get(key) != mb.get(key):
            out.append(f"{a.name}: metadata {key!r} differs")
    return out, len(ha)


def metrics_rows(path):
    rows = []
    for line in path.read_text().splitlines():
        row = json.loads(line)
        rows.append({k: v for k, v in row.items() if k not in WALL_CLOCK})
    return rows


def compare_metrics(a, b):
    """Differences between two metrics logs, row by row, wall-clock fields left out."""
    ra, rb = metrics_rows(a), metrics_rows(b)
    out = []
    if len(ra) != len(rb):
        out.append(f"metrics.jsonl: {len(ra)} rows vs {len(rb)}")
    for i, (x, y) in enumerate(zip(ra, rb)):
        if x != y:
            keys = sorted(k for k in set(x) | set(y) if x.get(k) != y.get(k))
            out.append(f"metrics.jsonl row {i + 1} ({x.get('kind')} step {x.get('step')}): {', '.join(keys)} differ")
    return out, len(ra)


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    run_a, run_b = Path(sys.argv[1]), Path(sys.argv[2])
    problems = []
    for name in ["last.safetensors", "best.safetensors"]:
        a, b = run_a / name, run_b / name
        if name == "best.safetensors" and not (a.exists() and b.exists()):
            continue
        diffs, tensors = compare_checkpoints(a, b)
        problems += diffs
        print(f"{name}: {tensors} tensors compared, {len(diffs)} differences")
    diffs, rows = compare_metrics(run_a / "metrics.jsonl", run_b / "metrics.jsonl")
    problems += diffs
    print(f"metrics.jsonl: {rows} rows compared (without {', '.join(sorted(WALL_CLOCK))}), {len(diffs)} differences")
    for p in problems:
        print("  " + p)
    print("same bits" if not problems else "DIFFERENT")
    sys.exit(1 if problems else 0)


if __name__ == "__main__":
    main()
