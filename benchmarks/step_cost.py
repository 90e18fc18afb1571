"""CPU cost of one idle physics step per robot x object, for two object geometries in one run.

    python benchmarks/step_cost.py [--objects pb_mug mug] [--old-rev 1be0308] [--steps 480] [--reps 3]

For every robot and object: the world is built and settled, then ``--reps`` times: ``World.reset()``
and ``--steps`` calls of ``stepSimulation`` with no motor command changed (the robot holds its
initial pose, the object rests on the table), timed in CPU time (``time.process_time``) of this
process. Objects other than pb_mug are measured with the pack committed at ``--old-rev`` (read
with ``git show``, given as a user pack overriding the built-in one) and with the working tree's,
alternating rep by rep. Prints a markdown table of CPU us per step (the minimum over reps: the
least disturbed by the machine's other load) and the ratio old / new.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from geometry_guard import old_pack  # noqa: E402

ROBOTS = ("kuka_claw", "baxter_2f", "kuka_allegro")


def step_us(task, steps: int) -> float:
    from e2r._pybullet import pb

    w = task.world
    w.reset()
    t0 = time.process_time()
    for _ in range(steps):
        pb.stepSimulation(physicsClientId=w.cid)
    return (time.process_time() - t0) / steps * 1e6


def main() -> int:
    from e2r import make_task

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", nargs="+", default=list(ROBOTS))
    ap.add_argument("--objects", nargs="+", default=["pb_mug", "mug"])
    ap.add_argument("--old-rev", default="1be0308")
    ap.add_argument("--steps", type=int, default=480)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for o in args.objects:
            if o != "pb_mug":
                old_pack(args.old_rev, o, Path(tmp))
        for r in args.robots:
            for o in args.objects:
                if o == "pb_mug":
                    t = make_task(r, o)
                    us = min(step_us(t, args.steps) for _ in range(args.reps))
                    t.close()
                    rows.append((r, o, us, us))
                    print(f"{r} {o}: {us:.0f} us/step", flush=True)
                    continue
                old, new = make_task(r, o, assets=tmp), make_task(r, o)
                a, b = [], []
                for _ in range(args.reps):
                    a.append(step_us(old, args.steps))
                    b.append(step_us(new, args.steps))
                old.close()
                new.close()
                rows.append((r, o, min(a), min(b)))
                print(f"{r} {o}: old {min(a):.0f} us/step, new {min(b):.0f}; old/new {min(a) / min(b):.2f}", flush=True)
    print(f"\n| robot | object | old us/step (rev {args.old_rev}) | new us/step | old / new |")
    print("| --- | --- | ---: | ---: | ---: |")
    for r, o, a, b in rows:
        print(f"| {r} | {o} | {a:.0f} | {b:.0f} | {a / b:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
