"""Simulated seconds per CPU second on both physics backends, per robot x object pair, in one run.

    python benchmarks/backend_speed.py [--n 20] [--seed 0] [--pairs kuka_claw:pb_mug,baxter_2f:mug,kuka_allegro:apple]

For each pair, the same N uniform random genomes are rolled out on PyBullet and on MuJoCo,
alternating backend rollout by rollout (the machine's load hits both alike), timed on CPU time
(``time.process_time``). Each rollout is then replayed as bare stepping (the recorded motor
commands and the same number of physics steps, no query: ``e2r.physics.base.bare_stepping``),
so that the Python bookkeeping share of a rollout is ``1 - bare / rollout``. Prints a Markdown
table: simulated s per CPU s on each backend, their ratio (goal >= 4) and MuJoCo's bookkeeping
share (goal < 20 %).
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

from e2r import make_task
from e2r.outcome import empty_outcomes
from e2r.physics.base import bare_stepping

PAIRS = "kuka_claw:pb_mug,baxter_2f:mug,kuka_allegro:apple"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pairs", default=PAIRS)
    args = ap.parse_args()
    import mujoco
    import pybullet  # noqa: F401
    from importlib.metadata import version

    print(f"# backend_speed n={args.n} seed={args.seed} python={platform.python_version()} "
          f"pybullet={version('pybullet')} mujoco={mujoco.__version__}")
    print("| robot | object | PyBullet sim s / CPU s | MuJoCo sim s / CPU s | ratio | MuJoCo bookkeeping | "
          "PyBullet bookkeeping |")
    print("|---|---|---|---|---|---|---|")
    for pair in args.pairs.split(","):
        robot, obj = pair.split(":")
        tasks = {sim: make_task(robot, obj, sim=sim) for sim in ("pybullet", "mujoco")}
        worlds = {sim: t.world for sim, t in tasks.items()}
        dt = tasks["pybullet"].sim.time_step
        g = np.random.default_rng(args.seed).uniform(-1, 1, (args.n, tasks["pybullet"].genome_dim))
        cpu = {s: 0.0 for s in worlds}
        bare = {s: 0.0 for s in worlds}
        steps = {s: 0 for s in worlds}
        for i in range(args.n):
            order = ("pybullet", "mujoco") if i % 2 == 0 else ("mujoco", "pybullet")
            for sim in order:
                w = worlds[sim]
                out = empty_outcomes(1, w.controller.T)
                record: list = []
                t0 = time.process_time()
                n_steps = w._rollout(w.controller.check(g[i])[0], out, 0, record)
                t1 = time.process_time()
                bare_stepping(w, record, n_steps)
                t2 = time.process_time()
                cpu[sim] += t1 - t0
                bare[sim] += t2 - t1
                steps[sim] += n_steps
        rate = {s: steps[s] * dt / cpu[s] for s in worlds}
        book = {s: 1.0 - bare[s] / cpu[s] for s in worlds}
        print(f"| {robot} | {obj} | {rate['pybullet']:.1f} | {rate['mujoco']:.1f} | "
              f"{rate['mujoco'] / rate['pybullet']:.2f} | {100 * book['mujoco']:.0f} % | {100 * book['pybullet']:.0f} % |",
              flush=True)
        for t in tasks.values():
            t.close()


if __name__ == "__main__":
    main()
