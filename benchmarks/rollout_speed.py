"""Rollout speed against the floor: bare ``stepSimulation`` with the same motor commands.

    python benchmarks/rollout_speed.py [--robot kuka_claw] [--object pb_mug] [--n 50] [--seed 0]

For each of N uniform random genomes it times one rollout (interpolation, motor commands, contact,
pose and self-collision queries, success check), then replays exactly the motor commands that
rollout sent, in the same scene from the same restored state, with nothing but
``stepSimulation`` for the same number of physics steps (the floor). Prints rollouts/s, physics
steps/s, the ratio rollout time / floor time (target <= 1.25), the world build time and peak RSS.
"""

from __future__ import annotations

import argparse
import platform
import resource
import time

import numpy as np

from e2r import make_task
from e2r.outcome import empty_outcomes
from e2r.sim import bare_stepping


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="kuka_claw")
    ap.add_argument("--object", default="pb_mug")
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    task = make_task(args.robot, args.object)
    t0 = time.perf_counter()
    world = task.world
    build_s = time.perf_counter() - t0
    genomes = np.random.default_rng(args.seed).uniform(-1, 1, (args.n, task.genome_dim))
    out = empty_outcomes(args.n, task.episode_steps)
    t_roll = t_bare = 0.0
    steps = 0
    for i, g in enumerate(genomes):
        record: list = []
        t0 = time.perf_counter()
        n_steps = world._rollout(g, out, i, record)
        t1 = time.perf_counter()
        bare_stepping(world, record, n_steps)
        t2 = time.perf_counter()
        t_roll += t1 - t0
        t_bare += t2 - t1
        steps += n_steps
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"# rollout_speed  robot={args.robot} object={args.object} n={args.n} seed={args.seed} "
          f"python={platform.python_version()} machine={platform.machine()}")
    print(f"world build            {build_s * 1e3:8.1f} ms")
    print(f"rollouts               {args.n:8d}  (valid {int(out.valid.sum())}, touched {int(out.touched.sum())}, "
          f"success {int(out.success.sum())})")
    print(f"physics steps          {steps:8d}  ({steps / args.n:.0f} per rollout, "
          f"{steps / args.n * task.sim.time_step:.2f} simulated s)")
    print(f"rollouts/s             {args.n / t_roll:8.2f}")
    print(f"steps/s (rollout)      {steps / t_roll:8.0f}")
    print(f"steps/s (bare floor)   {steps / t_bare:8.0f}")
    print(f"ratio rollout/bare     {t_roll / t_bare:8.3f}   (target <= 1.25)")
    print(f"simulated s per CPU s  {steps * task.sim.time_step / t_roll:8.1f}")
    print(f"peak RSS               {rss_mb:8.1f} MB")


if __name__ == "__main__":
    main()
