"""The paper's defaults against qd_grasp's variants (docs/fidelity.md), E2R and NSMBS on one pair.

    python benchmarks/fidelity_variants.py --robot baxter_2f --object apple --sim mujoco \\
        --budget 3000 --seed 3 --jobs 2 --out runs/fidelity_variants

Four ordinary ``e2r run`` processes into ``OUT/<algo>_<variant>`` (``--jobs`` at a time; finished runs
are kept and re-read): E2R and NSMBS, each with the paper's defaults ("paper") and with every
qd_grasp variant that is a switch ("qd_grasp"):

* ``archive_mode=novelty``, ``n_a=40`` (``int(0.4 * pop)``), ``archive_cap=25000``;
* ``tournament=0.15`` (multiBCSel tournaments of 0.15 N with put-back and a random fill);
* ``half_way=0.25`` (b4, b5 at T/4);
* ``b1_bounds``: qd_grasp's final-object bounds ``[[-0.35, 0.35], [-0.15, 0.2], [-0.2, 0.5]]`` on
  (dx, dy, z), here shifted by the object's rest x, y (measured on the settled scene);
* E2R only: ``impatience=qd_grasp`` (restarts at 501, 1002, ...: no effect before 25,100 rollouts with mu = 100, lambda = 50).

Prints per run: first success (0-based rollout index, or "-"), repertoire size, CPU seconds of the
run's process (``os.wait4``, the child's own user + system time) and its ratio to the paper-default
run of the same algorithm measured in this same invocation, and the run's peak resident memory.
Then the metric readings of docs/fidelity.md on each repertoire: AC with 4 cm cells (the
default), with 4 cm^3 cells (1.587 cm edges), and with the T/2 pose b4 counted besides the path up
to touch; GC (1 cm contact voxels) and the part of it the object surface crosses.
One seed: a side-by-side look at what the switches do, not a statistical comparison.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

QD_BD1_BOUNDS = ((-0.35, 0.35), (-0.15, 0.2), (-0.2, 0.5))
"""qd_grasp's bounds on (dx, dy, z) of the final object position (utils/constants.py BD bounds)."""


def qd_grasp_sets(algo: str, rest_xy: tuple[float, float]) -> list[str]:
    (xl, xh), (yl, yh), (zl, zh) = QD_BD1_BOUNDS
    x0, y0 = rest_xy
    bounds = [round(v, 6) for v in (x0 + xl, x0 + xh, y0 + yl, y0 + yh, zl, zh)]
    sets = ["archive_mode=novelty", "n_a=40", "archive_cap=25000", "tournament=0.15", "half_way=0.25",
            f"b1_bounds={json.dumps(bounds)}"]
    if algo == "e2r":
        sets.append("impatience=qd_grasp")
    return sets


def one(out: Path, algo: str, variant: str, sets: list[str], args) -> dict:
    d = out / f"{algo}_{variant}"
    summary, usage = d / "summary.json", d / "usage.json"
    if summary.exists() and usage.exists() and json.loads(summary.read_text()).get("finished"):
        return {**json.loads(summary.read_text()), **json.loads(usage.read_text())}
    cmd = [sys.executable, "-m", "e2r.cli", "run", "--robot", args.robot, "--object", args.object, "--algo", algo,
           "--seed", str(args.seed), "--budget", str(args.budget), "--sim", args.sim, "--no-progress",
           "--out", str(d), "--force"]
    for item in sets:
        cmd += ["--set", item]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
    _, status, ru = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"{algo} {variant}: e2r run exited {proc.returncode}")
    use = {"cpu_s": ru.ru_utime + ru.ru_stime, "peak_rss_mb": ru.ru_maxrss / 1024.0,
           "wall_s_measured": time.perf_counter() - t0, "sets": sets}
    usage.write_text(json.dumps(use))
    return {**json.loads(summary.read_text()), **use}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="baxter_2f")
    ap.add_argument("--object", default="apple")
    ap.add_argument("--sim", choices=["pybullet", "mujoco"], default="mujoco")
    ap.add_argument("--budget", type=int, default=3000)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default="runs/fidelity_variants")
    args = ap.parse_args()
    from e2r.physics.task import make_task

    task = make_task(args.robot, args.object, sim=args.sim)
    rest = task.world.info.rest_position
    task.close()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(a, v, [] if v == "paper" else qd_grasp_sets(a, (rest[0], rest[1])))
            for a in ("e2r", "nsmbs") for v in ("paper", "qd_grasp")]
    t0 = time.perf_counter()
    with ThreadPoolExecutor(args.jobs) as pool:
        res = dict(zip([(a, v) for a, v, _ in jobs], pool.map(lambda j: one(out, *j, args), jobs)))
    wall = time.perf_counter() - t0
    print(f"# fidelity_variants robot={args.robot} object={args.object} sim={args.sim} budget={args.budget} "
          f"seed={args.seed} jobs={args.jobs} wall={wall / 60:.1f} min (this invocation)")
    print(f"# object rest (x, y) = ({rest[0]:.4f}, {rest[1]:.4f}); qd_grasp sets: {' '.join(qd_grasp_sets('e2r', rest[:2]))}")
    print(f"{'algo':6s} {'variant':9s} {'rollouts':>8s} {'first success':>13s} {'repertoire':>10s} "
          f"{'CPU s':>8s} {'CPU / paper':>11s} {'peak RSS MB':>11s}")
    for (algo, variant), r in res.items():
        base = res[(algo, "paper")]["cpu_s"]
        fs = "-" if r["first_success_rollout"] is None else str(r["first_success_rollout"])
        print(f"{algo:6s} {variant:9s} {r['rollouts']:>8d} {fs:>13s} {r['successes']:>10d} {r['cpu_s']:>8.1f} "
              f"{r['cpu_s'] / base:>10.2f}x {r['peak_rss_mb']:>11.0f}")

    readings(out, res, args)


def readings(out: Path, res: dict, args) -> None:
    import numpy as np

    from e2r import load_repertoire, metrics
    from e2r.analysis.report import task_geometry

    geom = task_geometry(args.robot, args.object)
    lo, hi = geom.box_lo, geom.box_hi
    print("# metric readings (docs/fidelity.md): AC in % of the operational-space cells")
    print(f"{'algo':6s} {'variant':9s} {'AC 4 cm':>8s} {'AC 4 cm3':>8s} {'AC +b4':>8s} {'+b4 / AC':>8s} "
          f"{'GC':>4s} {'GC on surface':>13s}")
    for (algo, variant) in res:
        rep = load_repertoire(out / f"{algo}_{variant}")
        if not len(rep):
            print(f"{algo:6s} {variant:9s} (no success)")
            continue
        ac = metrics.approach_coverage(rep, lo, hi)
        ac_small = metrics.approach_coverage(rep, lo, hi, metrics.AC_CELL_4CM3)
        ac_b4 = metrics.approach_coverage(rep, lo, hi, extra_points=np.asarray(rep.b4))
        gc = metrics.grasp_coverage(rep.contact_point, surface_points=geom.surface_points)
        on = "-" if gc["on_surface"] is None else str(gc["on_surface"])
        print(f"{algo:6s} {variant:9s} {100 * ac:>8.3f} {100 * ac_small:>8.3f} {100 * ac_b4:>8.3f} "
              f"{ac_b4 / ac:>7.2f}x {gc['count']:>4d} {on:>13s}")


if __name__ == "__main__":
    main()
