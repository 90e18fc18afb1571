"""Two campaigns of one pair on two backends, side by side: does a conclusion carry over?

    python benchmarks/backend_table.py MUJOCO_DIR PYBULLET_DIR [--algos e2r nsmbs]

Each DIR is an ``e2r compare`` folder whose report was written (``runs.csv``; ``--report-only``
writes it for the finished runs). Printed per algorithm and backend: the seeds' first successes
(0-based rollout; ``-``: none), repertoire sizes, run success (k / n, Wilson 95 %), mean repertoire
size, approach and grasp coverage; then, per algorithm, the exact Mann-Whitney p between the
backends on repertoire size, AC and GC, and per backend E2R against NSMBS on the same.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from e2r.metrics import mann_whitney, wilson_interval
from e2r.runs.rundir import read_run


def read(d: Path) -> tuple[str, dict[str, list[dict]]]:
    rows = [r for r in csv.DictReader((d / "runs.csv").open()) if r["status"] == "ok"]
    sim = read_run(d / rows[0]["dir"]).backend if rows else None
    by: dict[str, list[dict]] = {}
    for r in rows:
        by.setdefault(r["algo"], []).append(r)
    for v in by.values():
        v.sort(key=lambda r: int(r["seed"]))
    return sim or "?", by


def first(r: dict) -> str:
    v = r.get("first_success_rollouts") or ""
    return str(int(v) - 1) if v not in ("", "None") else "-"  # the report counts rollouts (index + 1)


def p_exact(a, b) -> str:
    if len(a) == 0 or len(b) == 0:
        return "-"
    return f"{mann_whitney(a, b):.3g}"  # the report's exact two-sided test (ties included)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs=2, help="two e2r compare folders (e.g. MuJoCo, then PyBullet)")
    ap.add_argument("--algos", nargs="+", default=["e2r", "nsmbs"])
    args = ap.parse_args()
    camps = [read(Path(d)) for d in args.dirs]
    print("| algorithm | backend | runs | first success per seed | repertoire per seed | run success (95 % Wilson) "
          "| repertoire, mean | AC, mean | GC, mean |")
    print("|---|---|---|---|---|---|---|---|---|")
    for algo in args.algos:
        for sim, by in camps:
            rows = by.get(algo, [])
            k = sum(r["success"] == "True" for r in rows)
            lo, hi = wilson_interval(k, len(rows)) if rows else (float("nan"), float("nan"))
            rep = [int(r["repertoire_size"]) for r in rows]
            ac = [float(r["ac"] or 0) for r in rows]
            gc = [float(r["gc"] or 0) for r in rows]
            print(f"| {algo} | {sim} | {len(rows)} | {', '.join(first(r) for r in rows)} | "
                  f"{', '.join(map(str, rep))} | {k} / {len(rows)} [{lo:.0%}, {hi:.0%}] | "
                  f"{np.mean(rep) if rep else float('nan'):.1f} | {100 * np.mean(ac) if ac else float('nan'):.2f} % | "
                  f"{np.mean(gc) if gc else float('nan'):.1f} |")
    print()
    print("| comparison | repertoire p | AC p | GC p |")
    print("|---|---|---|---|")
    col = {"rep": "repertoire_size", "ac": "ac", "gc": "gc"}
    val = lambda rows, c: [float(r[col[c]] or 0) for r in rows]  # noqa: E731
    for algo in args.algos:
        (sa, a), (sb, b) = camps
        ra, rb = a.get(algo, []), b.get(algo, [])
        print(f"| {algo}: {sa} vs {sb} | " + " | ".join(p_exact(val(ra, c), val(rb, c)) for c in col) + " |")
    if {"e2r", "nsmbs"} <= set(args.algos):
        for sim, by in camps:
            ra, rb = by.get("e2r", []), by.get("nsmbs", [])
            print(f"| {sim}: e2r vs nsmbs | " + " | ".join(p_exact(val(ra, c), val(rb, c)) for c in col) + " |")


if __name__ == "__main__":
    main()
