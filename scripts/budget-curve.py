#!/usr/bin/env python3
"""PanosterS against PanosterK by training budget: each network's validation PQ and mIoU over the budget, as
an SVG picture and as table rows.

    scripts/budget-curve.py --out docs/img/s-k-budget.svg \
        --k1 runs/b32/tiny --s1 runs/b32/tiny-s --k4 runs/lv/k-4x --s4 runs/lv/s-4x

`--k1`/`--s1` are `scripts/seeds.py` folders of the 1x runs (`tiny`, `tiny-s`: every seedN/ inside is read),
`--k4`/`--s4` those of the longer runs. The budget of a validation is its step over the network's 1x step
count (1,600 for `tiny`, 3,600 for `tiny-s`: the same CPU time), so 1.0 is `tiny`'s budget. The 1x runs give
one point each at their end (mean over their seeds, the bar their range); a longer run gives its whole curve
(with its own, slower learning-rate decay, so its points before the end are not those of a shorter run).
Prints one row per point (network, budget, seeds, PQ, mIoU, RQ_th) and S/K of PQ where both have a point.
"""

import argparse
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from seeds import validations  # noqa: E402  (the one reader of a run's validation records)

STEPS_1X = {"K": 1600, "S": 3600}
COLOUR = {"K": "#1f77b4", "S": "#d62728"}


def seed_runs(folder):
    """The seedN/ run folders of a seeds.py folder that finished (have scores.json)."""
    return sorted(p for p in Path(folder).glob("seed*") if p.is_dir() and (p / "scores.json").exists())


def end_point(folder, net):
    """The 1x point: the mean and range over seeds of the last validation."""
    recs = [validations(r)[-1] for r in seed_runs(folder)]
    if not recs:
        raise SystemExit(f"budget-curve: {folder} has no finished seed run")
    step = recs[0]["step"]
    point = {"net": net, "budget": step / STEPS_1X[net], "seeds": len(recs)}
    for key in ("pq", "miou", "rq_th"):
        v = [r[key] for r in recs]
        point[key] = statistics.mean(v)
        point[key + "_range"] = (min(v), max(v))
    return point


def curve(folder, net):
    """Every validation of each longer run (one line per seed)."""
    lines = []
    for run in seed_runs(folder) or [p for p in Path(folder).glob("seed*") if (p / "metrics.jsonl").exists()]:
        pts = [{"net": net, "budget": r["step"] / STEPS_1X[net], "seeds": 1, "pq": r["pq"], "miou": r["miou"],
                "rq_th": r["rq_th"]} for r in validations(run)]
        if pts:
            lines.append((run.name, pts))
    return lines


def svg(points, lines, out):
    """Two panels (PQ, mIoU) over the budget."""
    w, ph, left, right, top = 720, 260, 60, 130, 30
    x_max = max([p["budget"] for p in points] + [p["budget"] for _, pts in lines for p in pts] + [1.0])
    s = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{2 * ph + 40}" font-family="sans-serif"'
         ' font-size="12">', f'<rect width="{w}" height="{2 * ph + 40}" fill="white"/>']
    for i, (key, title) in enumerate((("pq", "validation PQ"), ("miou", "validation mIoU"))):
        y0 = top + i * (ph + 10)
        y_max = 0.8

        def x(v):
            return left + v / x_max * (w - left - right)

        def y(v):
            return y0 + ph - 30 - min(v / y_max, 1.0) * (ph - 50)

        s.append(f'<text x="{left}" y="{y0 + 5}" font-weight="bold">{title} over the budget (1 = tiny\'s CPU time)</text>')
        for t in range(0, int(x_max) + 1):
            s.append(f'<line x1="{x(t)}" y1="{y(0)}" x2="{x(t)}" y2="{y(y_max)}" stroke="#eee"/>')
            s.append(f'<text x="{x(t)}" y="{y(0) + 15}" text-anchor="middle">{t}x</text>')
        for v in (0.0, 0.2, 0.4, 0.6, 0.8):
            s.append(f'<line x1="{left}" y1="{y(v)}" x2="{w - right}" y2="{y(v)}" stroke="#eee"/>')
            s.append(f'<text x="{left - 5}" y="{y(v) + 4}" text-anchor="end">{v:.1f}</text>')
        labelled = set()
        for name, pts in lines:
            net = pts[0]["net"]
            path = " ".join(f'{x(p["budget"]):.1f},{y(p[key]):.1f}' for p in pts)
            s.append(f'<polyline points="{path}" fill="none" stroke="{COLOUR[net]}" stroke-width="1.2" '
                     'stroke-opacity="0.6"/>')
            last = pts[-1]
            if (net, last["budget"]) not in labelled:
                labelled.add((net, last["budget"]))
                s.append(f'<text x="{x(last["budget"]) + 8}" y="{y(last[key]) + 14}" fill="{COLOUR[net]}">'
                         f'{"PanosterK" if net == "K" else "PanosterS"}: validations of each {last["budget"]:.0f}x run</text>')
        for p in points:
            lo, hi = p[key + "_range"]
            s.append(f'<line x1="{x(p["budget"])}" y1="{y(lo)}" x2="{x(p["budget"])}" y2="{y(hi)}" '
                     f'stroke="{COLOUR[p["net"]]}" stroke-width="2"/>')
            s.append(f'<circle cx="{x(p["budget"])}" cy="{y(p[key])}" r="4" fill="{COLOUR[p["net"]]}"/>')
            s.append(f'<text x="{x(p["budget"]) + 7}" y="{y(p[key]) - 6}" fill="{COLOUR[p["net"]]}">'
                     f'{p["net"]} 1x, {p["seeds"]} seeds</text>')
    s.append("</svg>")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".svg.tmp")
    tmp.write_text("\n".join(s) + "\n")
    tmp.replace(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, required=True)
    for net in ("k", "s"):
        ap.add_argument(f"--{net}1", type=Path, required=True)
        ap.add_argument(f"--{net}4", type=Path, action="append", default=[])
    a = ap.parse_args()
    points = [end_point(a.k1, "K"), end_point(a.s1, "S")]
    lines = [l for f in a.k4 for l in curve(f, "K")] + [l for f in a.s4 for l in curve(f, "S")]
    svg(points, lines, a.out)
    print("| network | budget | seeds | PQ | mIoU | RQ_th |")
    print("|---|---|---|---|---|---|")
    by_budget = {}
    for p in points + [p for _, pts in lines for p in pts]:
        print(f'| {p["net"]} | {p["budget"]:.2f}x | {p["seeds"]} | {p["pq"]:.3f} | {p["miou"]:.3f} | {p["rq_th"]:.3f} |')
        by_budget.setdefault(round(p["budget"], 2), {}).setdefault(p["net"], []).append(p["pq"])
    for b, nets in sorted(by_budget.items()):
        if "K" in nets and "S" in nets:
            print(f"S/K of PQ at {b}x: {statistics.mean(nets['S']) / statistics.mean(nets['K']):.2f}")
    print(f"picture: {a.out}")


if __name__ == "__main__":
    main()
