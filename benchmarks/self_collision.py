"""Self-collision check cost per control step: the 0.1 implementation (numpy AABB prefilter,
distance-0 query filtered in Python) against the current one (plain-Python prefilter, a query
that returns only points deeper than the threshold), on 300 states of 3 random kuka_claw
rollouts, both giving the same answers.

    python benchmarks/self_collision.py
"""
import sys
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))
import time  # noqa: E402
import numpy as np
from e2r.physics.task import make_task
from e2r._pybullet import pb
from e2r.physics.base import SELF_COLLISION_DEPTH
task = make_task("kuka_claw", "pb_mug"); w = task.world
c, body = w.cid, w.robot
def old():
    boxes = np.array([pb.getAABB(body, int(link), physicsClientId=c) for link in w._pair_links])
    lo, hi = boxes[:, 0], boxes[:, 1]
    a, b = w._pair_rows[:, 0], w._pair_rows[:, 1]
    overlap = np.all((lo[a] <= hi[b]) & (lo[b] <= hi[a]), axis=1)
    for la, lb in w._pairs[overlap]:
        for cp in pb.getClosestPoints(body, body, 0.0, int(la), int(lb), physicsClientId=c):
            if cp[8] < -SELF_COLLISION_DEPTH:
                return True
    return False
# collect states along a random rollout
states = []
g = np.random.default_rng(3).uniform(-1, 1, (3, task.genome_dim))
orig = w._self_collision
def rec():
    rec.n = getattr(rec, "n", 0) + 1
    if len(states) < 300 and rec.n % 5 == 0:
        states.append(pb.saveState(physicsClientId=c))
    return orig()
w._self_collision = rec
w.evaluate(g)
w._self_collision = orig
print(len(w._pairs), "monitored pairs;", len(states), "states")
answers = {}
for name, f in (("numpy prefilter + distance 0", old), ("python prefilter + depth query", orig)) * 2:
    t = 0.0; res = []
    for s in states:
        pb.restoreState(s, physicsClientId=c)
        t0 = time.perf_counter()
        for _ in range(20): r = f()
        t += time.perf_counter() - t0; res.append(r)
    print(f"{name:32s} {1e6 * t / (20 * len(states)):.1f} us/check, collisions {sum(res)}")
    answers[name] = res
assert len(set(map(tuple, answers.values()))) == 1, "the two checks disagree"
