"""A campaign report beside the paper's numbers: a Markdown side-by-side table.

    python benchmarks/paper_table.py REPORT_DIR [--robot baxter_2f]

REPORT_DIR is an ``e2r compare`` folder (or a copy of its report.json). For the robot, every
object of the campaign is pooled, as the paper pools its five YCB objects; the paper's numbers
are those its text states (Fig. 3 and Sec. V, "Results"): run success over 5 objects x 5 seeds at
200k (Baxter) or 400k (Kuka, Allegro) rollouts per run, and for Baxter the repertoire sizes.
Printed per algorithm: the paper's run success, this campaign's (k / n, Wilson 95 % interval),
whether the paper's rate lies in that interval; repertoire size (mean over runs); then the orders
the paper states (run success E2R >= NSMBS >= NS >= Random; repertoire NSMBS ~ E2R >> NS; AC and GC
E2R > NSMBS) and whether this campaign's means agree, with the report's exact Mann-Whitney p.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from e2r.metrics import wilson_interval

PAPER_RUN_SUCCESS = {  # Sec. V: "On each seed, E2R ...", rates over 5 objects x 5 seeds
    "baxter_2f": {"e2r": 1.00, "nsmbs": 0.96, "ns": 0.84, "random": 0.12},
    "kuka_claw": {"e2r": 1.00, "nsmbs": 0.64, "ns": 0.40, "random": 0.0},
    "kuka_allegro": {"e2r": 0.92, "nsmbs": 0.08, "ns": 0.08, "random": 0.0},  # NSMBS: "none exceeds 8 %"
}
PAPER_REPERTOIRE = {"baxter_2f": {"e2r": "~32k", "nsmbs": "~36k", "ns": "<7k", "random": "-"}}
PAPER_BUDGET = {"baxter_2f": 200_000, "kuka_claw": 400_000, "kuka_allegro": 400_000}
ALGOS = ("e2r", "nsmbs", "ns", "random")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("report", help="an e2r compare folder or its report.json")
    ap.add_argument("--robot", default=None, help="robot of the campaign (default: its first)")
    args = ap.parse_args()
    path = Path(args.report)
    path = path / "report.json" if path.is_dir() else path
    try:
        rep = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        sys.exit(f"cannot read {path}: {exc}; give an e2r compare folder (or its report.json)")
    robot = args.robot or rep["campaign"]["robots"][0]
    if robot not in PAPER_RUN_SUCCESS:
        sys.exit(f"the paper has no {robot!r}; choose one of {', '.join(PAPER_RUN_SUCCESS)}")
    runs = [r for r in rep["runs"] if r["robot"] == robot and r["status"] == "ok"]
    objects = sorted({r["object"] for r in runs})
    budget = rep["campaign"]["budget"]
    print(f"Paper: {robot}, 5 YCB objects x 5 seeds, {PAPER_BUDGET[robot]:,} rollouts per run, PyBullet. "
          f"Here: {robot} + {', '.join(objects)}, {len({r['seed'] for r in runs})} seeds, {budget:,} rollouts "
          f"per run ({PAPER_BUDGET[robot] / budget:.0f}x fewer).\n")
    print("| algorithm | run success, paper | run success, here (k / n, 95 % Wilson) | paper's rate in the interval | "
          "repertoire, paper | repertoire, here (mean; min-max) |")
    print("|---|---|---|---|---|---|")
    stats = {}
    for a in ALGOS:
        rs = [r for r in runs if r["algo"] == a]
        if not rs:
            continue
        k, n = sum(bool(r["success"]) for r in rs), len(rs)
        lo, hi = wilson_interval(k, n)
        sizes = [int(r["repertoire_size"]) for r in rs]
        mean = sum(sizes) / n
        stats[a] = {"rate": k / n, "size": mean, "ac": sum(r["ac"] for r in rs) / n, "gc": sum(r["gc"] for r in rs) / n}
        paper = PAPER_RUN_SUCCESS[robot][a]
        inside = "yes" if lo - 1e-12 <= paper <= hi + 1e-12 else "no"
        print(f"| {a} | {paper:.0%} | {k} / {n} = {k / n:.0%} [{lo:.0%}, {hi:.0%}] | {inside} | "
              f"{PAPER_REPERTOIRE.get(robot, {}).get(a, '-')} | {mean:,.1f}; {min(sizes):,}-{max(sizes):,} |")
    print()
    tests = {(t["baseline"]): t for t in rep.get("tests", []) if t["robot"] == robot and len(objects) == 1}

    def p_of(baseline: str, metric: str) -> str:
        t = tests.get(baseline)
        return f"p = {t[metric]['p']:.3g}" if t and metric in t else "p per object in report.md"

    def order(key: str, seq: tuple[str, ...]) -> str:
        vals = [stats[a][key] for a in seq if a in stats]
        return "yes" if all(x >= y for x, y in zip(vals, vals[1:])) else "no"

    print("| the paper says | here | agrees |")
    print("|---|---|---|")
    if all(a in stats for a in ALGOS):
        here = ", ".join(f"{a} {stats[a]['rate']:.0%}" for a in ALGOS)
        print(f"| run success E2R >= NSMBS >= NS >= Random | {here} | {order('rate', ALGOS)} |")
    if {"e2r", "nsmbs", "ns"} <= set(stats):
        s = stats
        big = "yes" if min(s["e2r"]["size"], s["nsmbs"]["size"]) > s["ns"]["size"] else "no"
        print(f"| repertoire E2R and NSMBS >> NS | E2R {s['e2r']['size']:,.1f}, NSMBS {s['nsmbs']['size']:,.1f}, "
              f"NS {s['ns']['size']:,.1f} ({p_of('ns', 'repertoire_size')}, E2R vs NS) | {big} |")
        for key, name in (("ac", "approach coverage (AC)"), ("gc", "grasp coverage (GC)")):
            fmt = "{:.4f}" if key == "ac" else "{:.1f}"
            agree = "yes" if s["e2r"][key] > s["nsmbs"][key] else "no"
            print(f"| {name} E2R > NSMBS (p < 1e-3) | E2R {fmt.format(s['e2r'][key])}, NSMBS "
                  f"{fmt.format(s['nsmbs'][key])} ({p_of('nsmbs', key)}) | {agree} |")


if __name__ == "__main__":
    main()
