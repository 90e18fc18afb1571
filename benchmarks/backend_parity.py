"""Parity of the two physics backends on random genomes: touch, self-collision, object-moved and
success rates, per robot x object pair, the same genomes on both.

    python benchmarks/backend_parity.py [--n 300] [--seed 0] [--pairs kuka_claw:pb_mug,baxter_2f:mug,kuka_allegro:apple]
                                        [--backends pybullet,mujoco]

Prints one Markdown table row per pair and backend (docs/mujoco-parity.md). "Object moved": the
object's centre at T is more than 1 cm from its resting position (valid rollouts).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from e2r import make_task

PAIRS = "kuka_claw:pb_mug,baxter_2f:mug,kuka_allegro:apple"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pairs", default=PAIRS)
    ap.add_argument("--backends", default="pybullet,mujoco")
    args = ap.parse_args()
    print("| robot | object | backend | n | valid | touched | self-collision | table contact | object moved | "
          "successes | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for pair in args.pairs.split(","):
        robot, obj = pair.split(":")
        for sim in args.backends.split(","):
            task = make_task(robot, obj, sim=sim)
            g = np.random.default_rng(args.seed).uniform(-1, 1, (args.n, task.genome_dim))
            rest = np.array(task.world.info.rest_position)
            t0 = time.process_time()
            out = task.evaluate(g)
            cpu = time.process_time() - t0
            moved = out.valid & (np.linalg.norm(out.b1 - rest, axis=1) > 0.01)
            n = len(g)
            pct = lambda m: f"{int(np.sum(m))} ({100 * np.mean(m):.1f} %)"  # noqa: E731
            print(f"| {robot} | {obj} | {sim} | {n} | {pct(out.valid)} | {pct(out.touched)} | {pct(out.self_collision)} "
                  f"| {pct(out.table_contact)} | {pct(moved)} | {int(out.success.sum())} | {cpu:.0f} |", flush=True)
            np.savez(f"/tmp/parity_{robot}_{obj}_{sim}.npz", valid=out.valid, touched=out.touched,
                     self_collision=out.self_collision, success=out.success, t_touch=out.t_touch)
            task.close()


if __name__ == "__main__":
    main()
