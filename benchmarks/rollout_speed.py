"""Rollout speed against the floor: bare ``stepSimulation`` with the same motor commands.

    python benchmarks/rollout_speed.py [--robot kuka_claw] [--object pb_mug] [--n 50] [--seed 0]
    python benchmarks/rollout_speed.py --robot all [--object mug] [--assets DIR] [--n 50]

For each of N uniform random genomes it times one rollout (interpolation, motor commands, contact,
pose and self-collision queries, success check), then replays exactly the motor commands that
rollout sent, in the same scene from the same restored state, with nothing but
``stepSimulation`` for the same number of physics steps (the floor). Prints rollouts/s, physics
steps/s, the ratio rollout time / floor time (target <= 1.25), the world build time and peak RSS.

``--robot all`` measures kuka_claw, baxter_2f and kuka_allegro one after the other, by default on
the YCB mug (``--object mug``), and ends with a summary table. Every built-in robot and object
ships with the package; user packs are found with ``--assets DIR`` (default: ``$E2R_ASSETS``).
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import time
from pathlib import Path

import numpy as np

from e2r import make_task
from e2r.outcome import empty_outcomes
from e2r.physics.base import bare_stepping

ALL_ROBOTS = ("kuka_claw", "baxter_2f", "kuka_allegro")


def measure(robot: str, obj: str, n: int, seed: int, assets: str | None, sim: str = "pybullet") -> dict:
    """Time ``n`` random rollouts of ``robot`` + ``obj`` and their bare-stepping floor."""
    task = make_task(robot, obj, assets=assets, sim=sim)
    t0 = time.perf_counter()
    world = task.world
    build_s = time.perf_counter() - t0
    genomes = np.random.default_rng(seed).uniform(-1, 1, (n, task.genome_dim))
    out = empty_outcomes(n, task.episode_steps)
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
    task.close()
    return dict(robot=robot, object=obj, n=n, build_s=build_s, steps=steps, t_roll=t_roll, t_bare=t_bare,
                valid=int(out.valid.sum()), touched=int(out.touched.sum()), success=int(out.success.sum()),
                time_step=task.sim.time_step)


def report(m: dict, seed: int) -> None:
    n, steps, t_roll, t_bare = m["n"], m["steps"], m["t_roll"], m["t_bare"]
    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"# rollout_speed  robot={m['robot']} object={m['object']} n={n} seed={seed} "
          f"python={platform.python_version()} machine={platform.machine()}")
    print(f"world build            {m['build_s'] * 1e3:8.1f} ms")
    print(f"rollouts               {n:8d}  (valid {m['valid']}, touched {m['touched']}, success {m['success']})")
    print(f"physics steps          {steps:8d}  ({steps / n:.0f} per rollout, {steps / n * m['time_step']:.2f} simulated s)")
    print(f"rollouts/s             {n / t_roll:8.2f}")
    print(f"steps/s (rollout)      {steps / t_roll:8.0f}")
    print(f"steps/s (bare floor)   {steps / t_bare:8.0f}")
    print(f"ratio rollout/bare     {t_roll / t_bare:8.3f}   (target <= 1.25)")
    print(f"simulated s per CPU s  {steps * m['time_step'] / t_roll:8.1f}")
    print(f"peak RSS               {rss_mb:8.1f} MB")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="kuka_claw", help=f"a robot name, or 'all' ({', '.join(ALL_ROBOTS)})")
    ap.add_argument("--object", default=None, help="object name (default: pb_mug, or mug with --robot all)")
    ap.add_argument("--assets", default=None, help="asset folder with user packs (default: $E2R_ASSETS)")
    ap.add_argument("--n", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sim", choices=["pybullet", "mujoco"], default="pybullet", help="physics backend")
    args = ap.parse_args()
    assets = args.assets or os.environ.get("E2R_ASSETS") or None
    robots = ALL_ROBOTS if args.robot == "all" else (args.robot,)
    obj = args.object or ("mug" if args.robot == "all" else "pb_mug")
    results = []
    for robot in robots:
        m = measure(robot, obj, args.n, args.seed, assets, args.sim)
        report(m, args.seed)
        results.append(m)
        print()
    if len(results) > 1:
        print(f"{'robot':14s} {'object':10s} {'rollouts/s':>10s} {'steps/s':>8s} {'ratio':>6s}  steps/rollout")
        for m in results:
            print(f"{m['robot']:14s} {m['object']:10s} {m['n'] / m['t_roll']:10.2f} {m['steps'] / m['t_roll']:8.0f} "
                  f"{m['t_roll'] / m['t_bare']:6.3f}  {m['steps'] / m['n']:.0f}")


if __name__ == "__main__":
    main()
