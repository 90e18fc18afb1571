"""Scaling: rollouts/s of the serial executor, the process pool and a Dask local cluster with 1
and 2 workers, on the same genomes, in one run; parallel efficiency and Dask / process ratio.

    python benchmarks/scaling.py                      # kuka_claw + pb_mug, 48 random genomes
    python benchmarks/scaling.py --robot baxter_2f --assets ../shared/assets --n 32

Each executor is started and warmed up (its workers build their worlds) outside the timing; the
timed batch is then evaluated ``--reps`` times and the best is kept. The outcomes of every
executor are checked bit-identical to the serial ones.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from dataclasses import fields
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from e2r import make_task  # noqa: E402
from e2r.runs.executors import DaskExecutor, ProcessExecutor, SerialExecutor  # noqa: E402
from e2r.outcome import Outcomes  # noqa: E402


def same(a: Outcomes, b: Outcomes) -> bool:
    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name), equal_nan=getattr(a, f.name).dtype.kind == "f")
               for f in fields(Outcomes))


def timed(ex, g: np.ndarray, reps: int) -> tuple[float, Outcomes]:
    ex.evaluate(g[: max(2, 2 * getattr(ex, "workers", 1))])  # warm-up: every worker builds its world
    best, out = float("inf"), None
    for _ in range(reps):
        t0 = time.perf_counter()
        out = ex.evaluate(g)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--robot", default="kuka_claw")
    ap.add_argument("--object", default="pb_mug")
    ap.add_argument("--assets", default=None)
    ap.add_argument("--n", type=int, default=48, help="genomes per timed batch")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--no-dask", action="store_true")
    ap.add_argument("--sim", choices=["pybullet", "mujoco"], default="pybullet", help="physics backend")
    args = ap.parse_args()
    task = make_task(args.robot, args.object, assets=args.assets, sim=args.sim)
    g = np.random.default_rng(0).uniform(-1, 1, (args.n, task.genome_dim))
    rows = []
    t, ref = timed(SerialExecutor(task), g, args.reps)
    rows.append(("serial", 1, args.n / t, 0.0, True))
    task.close()
    engines = [("process", ProcessExecutor)] + ([] if args.no_dask else [("dask", DaskExecutor)])
    for name, cls in engines:
        for w in args.workers:
            t0 = time.perf_counter()
            ex = cls(task, workers=w)
            start = time.perf_counter() - t0
            try:
                t, out = timed(ex, g, args.reps)
            finally:
                ex.close()
            rows.append((name, w, args.n / t, start, same(ref, out)))
    base = {name: r for name, w, r, _, _ in rows if w == 1}
    serial = rows[0][2]
    print(f"{args.robot} + {args.object}, {args.n} random genomes, best of {args.reps}; {task.episode_steps} control "
          "steps per rollout\n")
    print("| executor | workers | rollouts/s | per worker | vs serial | efficiency vs its 1 worker | start (s) | "
          "identical to serial |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
    for name, w, r, start, ok in rows:
        eff = r / (w * base[name]) if name in base else float("nan")
        print(f"| {name} | {w} | {r:.2f} | {r / w:.2f} | {r / serial:.2f} | {100 * eff:.1f} % | {start:.1f} | {ok} |")
    by = {(n, w): r for n, w, r, _, _ in rows}
    for w in args.workers:
        if ("dask", w) in by and ("process", w) in by:
            print(f"\ndask / process at {w} worker(s): {by[('dask', w)] / by[('process', w)]:.3f}")
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    print(f"peak RSS: this process {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB, "
          f"largest child {children:.0f} MB")
    if not all(ok for *_, ok in rows):
        sys.exit("outcomes differ between executors")


if __name__ == "__main__":
    main()
