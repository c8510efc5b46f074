#!/usr/bin/env python3
"""Trains one setting on several seeds and prints the mean and spread of every figure of its final validation.

    scripts/seeds.py [--seeds 0,1,2] [--jobs 2] [--out runs/seeds-NAME] [--real] -- TRAIN ARGS...

e.g. `scripts/seeds.py --out runs/seeds-tiny-s -- --preset tiny-s`. Each seed runs as
`panoster train ARGS --seed S --threads 1 --quiet --out OUT/seedS`, `--jobs` of them at once (the figures are
the same bits at every thread count, so one thread each loses nothing). A seed whose folder already holds
`scores.json` is read, not trained again. CPU minutes are the child's user + system time (os.wait4).
With `--real`, `scripts/real-scores.sh` scores each seed's `best.safetensors` on the shared sample's labelled
scans (PANOSTER_SAMPLE_DATA or ../shared/data/semantickitti-sample).

Prints a row per seed, then `mean +- sd [min, max]` per figure (sd over seeds, n - 1), and writes the same as
JSON to OUT/summary.json. PANOSTER (default target/release/panoster) picks the binary.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
from pathlib import Path

# (name, key in the last `valid` record of metrics.jsonl)
FIGURES = [
    ("PQ", "pq"),
    ("RQ_th", "rq_th"),
    ("PQ_th", "pq_th"),
    ("car RQ", "car_rq"),
    ("mIoU", "miou"),
    ("post PQ", "post_pq"),
    ("post RQ_th", "post_rq_th"),
    ("post car RQ", "post_car_rq"),
]
REAL = [("real mIoU_present", "miou_present"), ("real car IoU", "car_iou"), ("real car RQ", "car_rq")]


def validations(run):
    """The `valid` records of a run's metrics log, in order."""
    with open(run / "metrics.jsonl") as f:
        return [r for r in map(json.loads, f) if r.get("kind") == "valid"]


def last_validation(run):
    """The last `valid` record of a run's metrics log."""
    records = validations(run)
    if not records:
        sys.exit(f"seeds: {run}/metrics.jsonl has no validation record")
    return records[-1]


def real_scores(run, binary):
    """mIoU over present classes, car IoU and car RQ of best.safetensors on the shared labelled scans."""
    out = run / "real-scores"
    env = dict(os.environ, PANOSTER=binary, OUT=str(out))
    subprocess.run(["scripts/real-scores.sh", str(run / "best.safetensors")], env=env, check=True,
                   stdout=subprocess.DEVNULL)
    s = json.load(open(out / "raw.json"))
    car = s["per_class"]["car"]
    return {"miou_present": s["miou_present"], "car_iou": car["iou"], "car_rq": car["rq"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", required=True)
    ap.add_argument("--real", action="store_true")
    ap.add_argument("train_args", nargs=argparse.REMAINDER)
    a = ap.parse_args()
    args = a.train_args[1:] if a.train_args[:1] == ["--"] else a.train_args
    binary = os.environ.get("PANOSTER", "target/release/panoster")
    seeds = [int(s) for s in a.seeds.split(",")]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cpu = {}
    prior = out / "cpu.json"
    if prior.exists():
        cpu = {int(k): v for k, v in json.load(open(prior)).items()}
    todo = [s for s in seeds if not (out / f"seed{s}" / "scores.json").exists()]
    running = {}
    while todo or running:
        while todo and len(running) < a.jobs:
            s = todo.pop(0)
            run = out / f"seed{s}"
            log = open(out / f"seed{s}.log", "w")
            cmd = [binary, "train", *args, "--seed", str(s), "--threads", "1", "--quiet", "--out", str(run)]
            print("seeds: " + " ".join(cmd), flush=True)
            p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT)
            running[p.pid] = (s, p)
        pid, status, usage = os.wait4(-1, 0)
        if pid not in running:
            continue
        s, _ = running.pop(pid)
        if os.waitstatus_to_exitcode(status) != 0:
            sys.exit(f"seeds: seed {s} failed; see {out}/seed{s}.log")
        cpu[s] = (usage.ru_utime + usage.ru_stime) / 60
        json.dump(cpu, open(prior, "w"))
        print(f"seeds: seed {s} done in {cpu[s]:.1f} CPU-min", flush=True)
    rows = {}
    for s in seeds:
        run = out / f"seed{s}"
        v = last_validation(run)
        row = {name: v[key] for name, key in FIGURES}
        row["CPU-min"] = cpu.get(s, float("nan"))
        if a.real:
            r = real_scores(run, binary)
            row.update({name: r[key] for name, key in REAL})
        rows[s] = row
    names = list(next(iter(rows.values())).keys())
    width = {n: max(13, len(n) + 2) for n in names}
    print(f"{'seed':<6}" + "".join(f"{n:>{width[n]}}" for n in names))
    for s, row in rows.items():
        print(f"{s:<6}" + "".join(f"{row[n]:>{width[n]}.3f}" for n in names))
    summary = {}
    for n in names:
        # A seed trained by another command has no CPU time here: the figure is summarised over the others.
        xs = [rows[s][n] for s in seeds if not math.isnan(rows[s][n])]
        if not xs:
            continue
        sd = statistics.stdev(xs) if len(xs) > 1 else 0.0
        summary[n] = {"mean": statistics.fmean(xs), "sd": sd, "min": min(xs), "max": max(xs), "n": len(xs)}
        over = "" if len(xs) == len(seeds) else f" (over {len(xs)} of {len(seeds)} seeds)"
        print(f"{n:<18} {summary[n]['mean']:.3f} +- {sd:.3f} [{min(xs):.3f}, {max(xs):.3f}]{over}")
    json.dump({"args": args, "seeds": seeds, "rows": rows, "summary": summary},
              open(out / "summary.json", "w"), indent=1)


if __name__ == "__main__":
    main()
