"""Robustness trials per CPU second, per robot + object pair, and the 1,000 grasps x 50 trials goal.

    python benchmarks/robustness_speed.py [--pairs kuka_claw:pb_mug,baxter_2f:gelatin_box] [--grasps 3]
                                          [--trials 4] [--criteria mdr,osdr,shake] [--seed 0] [--sim pybullet]

For every pair it takes up to ``--grasps`` stored successes of ``tests/fixtures/<robot>_grasps.npz``
(``<robot>_grasps_mujoco.npz`` with ``--sim mujoco``; scripted grasps, re-checked here), and times in this process, on CPU time (``time.process_time``,
so that the other loads of a shared machine count less): one nominal rollout per grasp, then
``--trials`` trials of every criterion per grasp, exactly as ``e2r robustness`` runs them
(:class:`e2r.analysis.robustness.RobustnessTask`). It prints trials per CPU second per pair and criterion,
each criterion's CPU per trial as a multiple of the nominal rollout's measured in the same run,
the peak resident memory, and the projected wall time of 1,000 grasps x 50 trials on 2 cores (the mean CPU time per trial x
50,000 / 2 / the 2-worker efficiency, default 0.8 as measured in docs/throughput.md).
"""

from __future__ import annotations

import argparse
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

from e2r import make_task
from e2r.analysis.robustness import CRITERIA, CRITERION_ID, RobustnessTask, verdict

FIXTURES = Path(__file__).resolve().parents[1] / "tests" / "fixtures"
sys.path.insert(0, str(FIXTURES))
from make_fixtures import grasps_file  # noqa: E402  (tests/fixtures: the one rule for the file names)
DEFAULT_PAIRS = "kuka_claw:pb_mug,kuka_claw:apple,baxter_2f:gelatin_box,kuka_allegro:mug"


def measure(robot: str, obj: str, grasps: int, trials: int, criteria: list[str], seed: int,
            backend: str = "pybullet") -> dict:
    task = make_task(robot, obj, backend=backend)
    with np.load(grasps_file(robot, backend)) as z:  # the backend's own scripted successes
        g = z[f"{obj}_success"][:grasps]
    t0 = time.process_time()
    task.world  # build once
    build = time.process_time() - t0
    t0 = time.process_time()
    nominal = task.evaluate(g)
    t_nominal = (time.process_time() - t0) / max(1, len(g))
    held = bool(nominal.success.any())
    if held:
        g = g[nominal.success]
    # else: the grasps were made in PyBullet and fail on this backend; their trials are still timed
    # (full episodes without the 1 s hold, so the rate is an upper bound), and the row says so
    rt = RobustnessTask(task, seed=seed)
    d = task.genome_dim
    out: dict = {"backend": backend, "robot": robot, "object": obj, "grasps": len(g), "nominal_successes": held, "build_cpu_s": build, "nominal_cpu_s": t_nominal,
                 "criteria": {}}
    for c in criteria:
        rows = np.zeros((len(g) * trials, d + 3))
        for i in range(len(g)):
            for t in range(trials):
                r = i * trials + t
                rows[r, :d] = g[i]
                rows[r, d:] = (CRITERION_ID[c], i, t)
        t0 = time.process_time()
        res = rt.evaluate(rows)
        cpu = time.process_time() - t0
        passed = [verdict(c, bool(s), int(p)) for s, p in zip(res.success, res.post_hold)]
        out["criteria"][c] = {"trials": len(rows), "cpu_s": cpu, "per_trial_s": cpu / max(1, len(rows)),
                              "passed": int(sum(passed))}
    task.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", default=DEFAULT_PAIRS, help="robot:object,... (default: %(default)s)")
    ap.add_argument("--grasps", type=int, default=3)
    ap.add_argument("--trials", type=int, default=4, help="trials per grasp and criterion")
    ap.add_argument("--criteria", default="mdr,osdr,jsdr,fdr,shake,open")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sim", default="pybullet", help="physics backend (default pybullet)")
    ap.add_argument("--efficiency", type=float, default=0.8, help="2-worker parallel efficiency for the projection")
    args = ap.parse_args()
    crits = [c for c in args.criteria.split(",") if c]
    unknown = set(crits) - set(CRITERIA)
    if unknown:
        raise SystemExit(f"unknown criteria {sorted(unknown)}")
    print(f"# robustness_speed ({args.sim}): {platform.processor() or platform.machine()}, python {platform.python_version()}, "
          f"{args.grasps} grasps x {args.trials} trials per criterion, CPU time")
    print("| robot | object | grasps | nominal rollout (CPU s) | " + " | ".join(f"{c} trials/CPU s (passed, CPU per trial / nominal rollout's)" for c in crits)
          + " |")
    print("|---|---|---|---|" + "---|" * len(crits))
    all_per_trial = []
    mdr_per_trial = []
    for pair in args.pairs.split(","):
        robot, obj = pair.split(":")
        m = measure(robot, obj, args.grasps, args.trials, crits, args.seed, args.sim)
        cells = []
        for c in crits:
            r = m["criteria"][c]
            ratio = r["per_trial_s"] / m["nominal_cpu_s"] if m["nominal_cpu_s"] else float("nan")
            cells.append(f"{1 / r['per_trial_s']:.2f} ({r['passed']}/{r['trials']}, {ratio:.2f}x nominal)")
            all_per_trial.append(r["per_trial_s"])
            if c == "mdr":
                mdr_per_trial.append(r["per_trial_s"])
        note = "" if m["nominal_successes"] else " (none succeeds here: timed without hold)"
        print(f"| {robot} | {obj} | {m['grasps']}{note} | {m['nominal_cpu_s']:.3f} | " + " | ".join(cells) + " |",
              flush=True)
    per = float(np.mean(mdr_per_trial or all_per_trial))
    hours = per * 50_000 / 2 / args.efficiency / 3600
    print(f"\nmean CPU s per {'mdr ' if mdr_per_trial else ''}trial: {per:.3f} ({1 / per:.2f} trials per CPU s); "
          f"1,000 grasps x 50 trials on 2 cores at {args.efficiency:.0%} efficiency: {hours:.2f} h "
          f"({'meets' if hours <= 1 else 'misses'} the 1 h goal)")
    print(f"peak resident memory: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
