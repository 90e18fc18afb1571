"""CPU time per 1,000 rollouts on one core, per robot (docs/usage.md, "How long").

    python benchmarks/cpu_per_1000.py [--object pb_mug] [--n 60] [--robots kuka_claw baxter_2f kuka_allegro]

For each robot it builds the world (not timed), then rolls out ``n`` uniform random genomes in this
process and reports the process CPU time (``time.process_time``) scaled to 1,000 rollouts, and the
wall time beside it (on a loaded machine wall time is several times the CPU time). Random genomes
are mostly misses; a success adds the 1 s hold, so a run with many successes is a little slower.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from e2r import make_task


def measure(robot: str, obj: str, n: int, seed: int) -> dict:
    task = make_task(robot, obj)
    task.world  # build and settle: not timed
    genomes = np.random.default_rng(seed).uniform(-1.0, 1.0, (n, task.genome_dim))
    c0, w0 = time.process_time(), time.perf_counter()
    out = task.evaluate(genomes)
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    task.close()
    return {"robot": robot, "object": obj, "n": n, "cpu_s_per_1000": round(1000 * cpu / n, 1),
            "wall_s_per_1000": round(1000 * wall / n, 1), "successes": int(out.success.sum())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--object", default="pb_mug")
    ap.add_argument("--robots", nargs="+", default=["kuka_claw", "baxter_2f", "kuka_allegro"])
    ap.add_argument("--n", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    for robot in args.robots:
        print(json.dumps(measure(robot, args.object, args.n, args.seed)), flush=True)


if __name__ == "__main__":
    main()
