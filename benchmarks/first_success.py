"""Rollouts to the first success: the four algorithms x K seeds on one robot/object.

    python benchmarks/first_success.py --budget 6000 --seeds 5 --jobs 2 --out runs/first_success
    python benchmarks/first_success.py ... --set eligibility=morel    # hyper-parameters for every run

Each (algorithm, seed) is an ordinary ``e2r run`` into ``OUT/<algo>_s<seed>`` (resumable: finished
runs are kept), ``--jobs`` of them at a time as separate processes, seed by seed (so that a partial
benchmark covers every algorithm). Prints, per algorithm: runs with at least one success, median
rollouts to the first success (over the runs that found one), median / max repertoire size, the
first success and repertoire size per seed, plus the total wall time.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ALGOS = ("e2r", "nsmbs", "ns", "random")


def one(out: Path, algo: str, seed: int, args) -> dict:
    d = out / f"{algo}_s{seed}"
    summary = d / "summary.json"
    if summary.exists() and json.loads(summary.read_text()).get("finished"):
        return json.loads(summary.read_text())
    cmd = [sys.executable, "-m", "e2r.cli", "run", "--robot", args.robot, "--object", args.object, "--algo", algo,
           "--seed", str(seed), "--budget", str(args.budget), "--no-progress"]
    for item in args.set or []:
        cmd += ["--set", item]
    cmd += ["--sim", args.sim]
    cmd += ["--resume", str(d)] if (d / "checkpoint.npz").exists() else ["--out", str(d)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return json.loads(summary.read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="kuka_claw")
    ap.add_argument("--object", default="pb_mug")
    ap.add_argument("--budget", type=int, default=6000)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--algos", nargs="+", default=list(ALGOS))
    ap.add_argument("--out", default="runs/first_success")
    ap.add_argument("--sim", choices=["pybullet", "mujoco"], default="pybullet", help="physics backend")
    ap.add_argument("--set", action="append", metavar="NAME=VALUE",
                    help="hyper-parameter for every run (repeatable), e.g. eligibility=morel")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs = [(a, s) for s in range(args.seeds) for a in args.algos]
    with ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(lambda job: (job, one(out, job[0], job[1], args)), jobs))
    wall = time.perf_counter() - t0
    print(f"# first_success  robot={args.robot} object={args.object} budget={args.budget} seeds={args.seeds} "
          f"jobs={args.jobs} set={args.set or []} wall={wall / 60:.1f} min")
    print(f"{'algo':8s} {'runs with success':>18s} {'median first success':>21s} {'median repertoire':>18s} {'max':>6s}")
    for algo in args.algos:
        rows = [r for (a, _), r in results if a == algo]
        firsts = [r["first_success_rollout"] for r in rows if r["first_success_rollout"] is not None]
        sizes = [r["successes"] for r in rows]
        med = f"{statistics.median(firsts):.0f}" if firsts else "-"
        print(f"{algo:8s} {len(firsts):>12d} / {len(rows):<4d} {med:>21s} {statistics.median(sizes):>18.0f} {max(sizes):>6d}")
    print("per seed (first success, 0-based rollout index; repertoire size):")
    for algo in args.algos:
        rows = sorted(((s, r) for (a, s), r in results if a == algo), key=lambda x: x[0])
        fs = ", ".join("-" if r["first_success_rollout"] is None else str(r["first_success_rollout"]) for _, r in rows)
        print(f"{algo:8s} first: {fs}   repertoire: {', '.join(str(r['successes']) for _, r in rows)}")


if __name__ == "__main__":
    main()
