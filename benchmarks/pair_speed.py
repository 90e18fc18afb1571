"""CPU cost of every robot x object pair, for two object geometries measured in one run.

    python benchmarks/pair_speed.py [--n 16] [--seed 0] [--old-rev 1be0308] [--objects mug ...] [--robots ...]

For every robot x object pair it rolls out the same ``--n`` uniform random genomes with the object
geometry committed at ``--old-rev`` (the pack read with ``git show`` and given to e2r as a user
pack overriding the built-in one) and with the working tree's built-in pack, alternating old/new
pair by pair so that both see the same machine load. Time is CPU time of this process
(``time.process_time``) spent in the rollouts only (the world is built and settled first). Prints
two markdown tables (old, new): CPU s per rollout and simulated s per CPU s, and the ratio
new/old of the simulated s per CPU s. Pairs whose assets digest is the same for both geometries
are measured twice all the same (their ratio shows this machine's noise).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from geometry_guard import old_pack  # noqa: E402

ROBOTS = ("kuka_claw", "baxter_2f", "kuka_allegro")
OBJECTS = ("pb_mug", "apple", "chips_can", "gelatin_box", "mug", "power_drill")


def measure(robot: str, obj: str, n: int, seed: int, assets: str | None) -> dict:
    """CPU s and simulated s of ``n`` random rollouts of ``robot`` + ``obj``."""
    from e2r import make_task
    from e2r.outcome import empty_outcomes

    task = make_task(robot, obj, assets=assets)
    world = task.world  # built and settled, not timed
    genomes = np.random.default_rng(seed).uniform(-1, 1, (n, task.genome_dim))
    out = empty_outcomes(n, task.episode_steps)
    steps = 0
    t0 = time.process_time()
    for i, g in enumerate(genomes):
        steps += world._rollout(g, out, i)
    cpu = time.process_time() - t0
    digest = task.assets_digest()
    task.close()
    return {"cpu_per_rollout": cpu / n, "sim_per_cpu": steps * task.sim.time_step / cpu, "digest": digest,
            "touched": int(out.touched.sum()), "success": int(out.success.sum())}


def table(results: dict, robots, objects, key: str, fmt: str) -> str:
    lines = ["| robot | " + " | ".join(objects) + " |", "| --- |" + " --- |" * len(objects)]
    for r in robots:
        lines.append(f"| {r} | " + " | ".join(format(results[(r, o)][key], fmt) for o in objects) + " |")
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--old-rev", default="1be0308")
    ap.add_argument("--robots", nargs="+", default=list(ROBOTS))
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS))
    ap.add_argument("--no-old", action="store_true", help="measure the working tree's geometry only")
    args = ap.parse_args()
    old: dict = {}
    new: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        for o in args.objects:
            if o != "pb_mug" and not args.no_old:
                old_pack(args.old_rev, o, Path(tmp))
        for r in args.robots:
            for o in args.objects:
                assets = tmp if o != "pb_mug" else None
                new[(r, o)] = measure(r, o, args.n, args.seed, None)
                old[(r, o)] = new[(r, o)] if args.no_old else measure(r, o, args.n, args.seed, assets)
                a, b = old[(r, o)], new[(r, o)]
                if args.no_old:
                    print(f"{r} {o}: {b['cpu_per_rollout']:.3f} CPU s/rollout ({b['sim_per_cpu']:.1f} sim s/CPU s)", flush=True)
                    continue
                print(f"{r} {o}: old {a['cpu_per_rollout']:.3f} CPU s/rollout ({a['sim_per_cpu']:.1f} sim s/CPU s), "
                      f"new {b['cpu_per_rollout']:.3f} ({b['sim_per_cpu']:.1f}); ratio {b['sim_per_cpu'] / a['sim_per_cpu']:.2f}"
                      f"{'' if a['digest'] != b['digest'] else ' (same files)'}", flush=True)
    for name, res in ((("new", new),) if args.no_old else (("old", old), ("new", new))):
        print(f"\n### {name} geometry ({'rev ' + args.old_rev if name == 'old' else 'working tree'}), {args.n} random genomes per pair\n")
        print("CPU s per rollout:\n")
        print(table(res, args.robots, args.objects, "cpu_per_rollout", ".3f"))
        print("\nsimulated s per CPU s:\n")
        print(table(res, args.robots, args.objects, "sim_per_cpu", ".1f"))
    if args.no_old:
        return 0
    ratio = {k: {"ratio": new[k]["sim_per_cpu"] / old[k]["sim_per_cpu"]} for k in new}
    print("\n### new / old, simulated s per CPU s (> 1: the new geometry is cheaper)\n")
    print(table(ratio, args.robots, args.objects, "ratio", ".2f"))
    changed = sorted({o for (r, o) in new if new[(r, o)]["digest"] != old[(r, o)]["digest"]})
    print(f"\nobjects whose files differ between the geometries: {', '.join(changed) or 'none'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
