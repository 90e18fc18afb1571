"""Simulated s per CPU s of named MuJoCo settings against PyBullet on random genomes, in one process.

    python benchmarks/mujoco_settings_speed.py ROBOT OBJECT N SETTING[,SETTING...]

SETTING: names of ``benchmarks/mujoco_contact_sweep.py``'s ``SETTINGS`` (changes from revision 1's
settings). The same N uniform random genomes (seed 0) on PyBullet and on one MuJoCo world per
setting, alternating the order rollout by rollout; CPU time (``time.process_time``); prints each
rate and its ratio to PyBullet's (the goal of issue 12: >= 4).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))


def main() -> None:
    from mujoco_contact_sweep import REV1, SETTINGS

    from e2r import make_task
    from e2r.outcome import empty_outcomes
    from e2r.physics.mujoco import MuJoCoSettings, MuJoCoWorld

    if len(sys.argv) != 5:
        raise SystemExit(__doc__.splitlines()[2].strip())
    robot, obj, n, names = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4].split(",")
    task = make_task(robot, obj)
    worlds = {"pybullet": task.world}
    for name in names:
        worlds[name] = MuJoCoWorld(task.robot, task.object, task.sim, settings=MuJoCoSettings(**{**REV1, **SETTINGS[name]}))
    g = np.random.default_rng(0).uniform(-1, 1, (n, task.genome_dim))
    cpu = {k: 0.0 for k in worlds}
    steps = {k: 0 for k in worlds}
    for i in range(n):
        order = list(worlds.items()) if i % 2 == 0 else list(worlds.items())[::-1]
        for k, w in order:
            out = empty_outcomes(1, w.controller.T)
            t0 = time.process_time()
            steps[k] += w._rollout(w.controller.check(g[i])[0], out, 0)
            cpu[k] += time.process_time() - t0
    dt = task.sim.time_step
    base = steps["pybullet"] * dt / cpu["pybullet"]
    for k in worlds:
        r = steps[k] * dt / cpu[k]
        print(f"| {robot} | {obj} | {k} | {r:.1f} | {r / base:.2f} |", flush=True)


if __name__ == "__main__":
    main()
