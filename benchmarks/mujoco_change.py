"""Judge a change of MuJoCo settings: the same genomes under settings A and B, outcomes and CPU time.

    python benchmarks/mujoco_change.py --b sleep=true [--a ''] [--n 200] [--seed 0]
                                       [--pairs kuka_claw:pb_mug,baxter_2f:mug,kuka_allegro:apple]
                                       [--stored] [--runs DIR ...]

``--a`` and ``--b`` are ``MuJoCoSettings`` keyword changes from the current defaults
(``name=value,...``; values parsed as Python literals, ``true``/``false`` accepted), plus one
pseudo-setting, ``offset=SIGMA``: every rollout's object is moved by a normal offset of SIGMA m
per axis after the restore (``e2r.perturb.Perturbation``, seeded by the rollout's index), which
measures how chaotic the outcomes are (``--a '' --b offset=1e-9``: the same physics, the object
a nanometre away), the floor against which a change of settings is judged. For every pair
the same N uniform random genomes (seed ``--seed``) are rolled out under A and B, alternating A
and B rollout by rollout and timed on CPU time (``time.process_time``; world building excluded).
Printed per pair, as Markdown rows: per setting the touched, self-collision, object-moved (> 1 cm)
and success counts, then the genomes whose outcome differs (valid, touched, t_touch, success, or
b1 by more than 1 mm), and B's CPU time per rollout against A's.

``--stored`` also replays every stored MuJoCo scripted grasp (tests/fixtures/<robot>_grasps_mujoco.npz,
or those of ``--fixtures DIR``, e.g. an older revision's files from git) under A and B; ``--runs DIR`` replays every success of the run directories under DIR (their
stored genomes; e.g. a campaign's folder). Both print how many still succeed under each setting.
"""

from __future__ import annotations

import argparse
import ast
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PAIRS = "kuka_claw:pb_mug,baxter_2f:mug,kuka_allegro:apple"


def parse_changes(text: str) -> dict:
    """``'sleep=true,sleep_tolerance=1e-4'`` -> ``{'sleep': True, 'sleep_tolerance': 0.0001}``."""
    out: dict = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        name, _, value = item.partition("=")
        v = {"true": "True", "false": "False"}.get(value.strip().lower(), value.strip())
        out[name.strip()] = ast.literal_eval(v)
    return out


class Setting:
    """A MuJoCo world under settings ``kw`` (and the ``offset`` pseudo-setting)."""

    def __init__(self, task, kw: dict) -> None:
        from e2r.physics.mujoco import MuJoCoSettings, MuJoCoWorld

        kw = dict(kw)
        self.offset = float(kw.pop("offset", 0.0))
        self.world = MuJoCoWorld(task.robot, task.object, task.sim, settings=MuJoCoSettings(**kw))
        self.info = self.world.info

    def evaluate(self, g: np.ndarray, first: int = 0):
        """Outcomes of the (n, d) genomes ``g``; ``first``: the index of g[0] (seeds the offsets)."""
        if not self.offset:
            return self.world.evaluate(g)
        from e2r.perturb import Perturbation

        ps = [Perturbation(object_offset=tuple(np.random.default_rng(first + i).normal(0.0, self.offset, 3)))
              for i in range(len(g))]
        return self.world.evaluate(g, ps)


def worlds(robot: str, obj: str, kws: dict[str, dict]):
    from e2r import make_task

    task = make_task(robot, obj, sim="mujoco")
    return task, {k: Setting(task, kw) for k, kw in kws.items()}


def random_pair(robot: str, obj: str, kws: dict[str, dict], n: int, seed: int) -> str:
    task, ws = worlds(robot, obj, kws)
    g = np.random.default_rng(seed).uniform(-1, 1, (n, task.genome_dim))
    outs: dict = {k: [] for k in ws}
    cpu = {k: 0.0 for k in ws}
    names = list(ws)
    for i in range(n):
        for k in (names if i % 2 == 0 else names[::-1]):
            t0 = time.process_time()
            outs[k].append(ws[k].evaluate(g[i:i + 1], i))
            cpu[k] += time.process_time() - t0
    rows = []
    cols = {}
    for k in names:
        o = outs[k]
        valid = np.array([x.valid[0] for x in o])
        moved = np.array([x.valid[0] and np.linalg.norm(x.b1[0] - np.asarray(ws[k].info.rest_position)) > 0.01 for x in o])
        cols[k] = dict(touched=sum(bool(x.touched[0]) for x in o), self_coll=sum(bool(x.self_collision[0]) for x in o),
                       moved=int(moved.sum()), success=sum(bool(x.success[0]) for x in o), valid=int(valid.sum()))
        rows.append(f"| {robot} | {obj} | {k} | {n} | {cols[k]['valid']} | {cols[k]['touched']} | "
                    f"{cols[k]['self_coll']} | {cols[k]['moved']} | {cols[k]['success']} | "
                    f"{1000 * cpu[k] / n:.0f} |")
    a, b = names
    differ = 0
    for x, y in zip(outs[a], outs[b]):
        same = (x.valid[0] == y.valid[0] and x.touched[0] == y.touched[0] and x.t_touch[0] == y.t_touch[0]
                and x.success[0] == y.success[0]
                and (not x.valid[0] or np.linalg.norm(x.b1[0] - y.b1[0]) <= 1e-3))
        differ += not same
    rows.append(f"| {robot} | {obj} | {b} vs {a} | | differ: {differ} / {n} | | | | | CPU ratio {cpu[a] / cpu[b]:.2f}x |")
    task.close()
    return "\n".join(rows)


def stored(kws: dict[str, dict], fixtures: Path) -> None:
    tot = {k: 0 for k in kws}
    n_all = 0
    for robot in ("baxter_2f", "kuka_allegro", "kuka_claw"):
        with np.load(fixtures / f"{robot}_grasps_mujoco.npz") as d:
            data = {k[:-len("_success")]: d[k] for k in d.files if k.endswith("_success")}
        for obj, g in data.items():
            if not len(g):
                continue
            task, ws = worlds(robot, obj, kws)
            held = {k: int(w.evaluate(g).success.sum()) for k, w in ws.items()}
            for k in held:
                tot[k] += held[k]
            n_all += len(g)
            print(f"| {robot} | {obj} | {len(g)} | " + " | ".join(str(held[k]) for k in kws) + " |", flush=True)
            task.close()
    print(f"| all | | {n_all} | " + " | ".join(str(tot[k]) for k in kws) + " |", flush=True)


def stored_runs(kws: dict[str, dict], root: Path) -> None:
    from e2r import load_repertoire
    from e2r.rundir import read_run

    tot = {k: 0 for k in kws}
    n_all = 0
    cache: dict = {}
    for cfg in sorted(root.rglob("config.json")):  # a campaign folder or run folders
        rec = read_run(cfg.parent)
        rep = load_repertoire(rec.path)
        if rec.backend != "mujoco" or not len(rep):
            continue
        key = (rec.robot, rec.object)
        if key not in cache:
            cache[key] = worlds(rec.robot, rec.object, kws)
        g = np.asarray(rep.genome)
        held = {k: int(w.evaluate(g).success.sum()) for k, w in cache[key][1].items()}
        for k in held:
            tot[k] += held[k]
        n_all += len(g)
        print(f"| {rec.path.relative_to(root)} | {len(g)} | " + " | ".join(str(held[k]) for k in kws) + " |", flush=True)
    print(f"| all | {n_all} | " + " | ".join(str(tot[k]) for k in kws) + " |", flush=True)
    for task, _ in cache.values():
        task.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--a", default="", help="MuJoCoSettings changes of setting A (default: the defaults)")
    ap.add_argument("--b", required=True, help="MuJoCoSettings changes of setting B, e.g. sleep=true")
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--pairs", default=PAIRS)
    ap.add_argument("--stored", action="store_true", help="also replay the stored MuJoCo fixture grasps")
    ap.add_argument("--fixtures", type=Path, default=ROOT / "tests" / "fixtures",
                    help="folder of the <robot>_grasps_mujoco.npz files for --stored (default: tests/fixtures)")
    ap.add_argument("--runs", type=Path, nargs="*", default=[], help="also replay these run folders' successes")
    args = ap.parse_args()
    import mujoco

    kws = {"A": parse_changes(args.a), "B": parse_changes(args.b)}
    print(f"# mujoco_change A={kws['A']} B={kws['B']} n={args.n} seed={args.seed} mujoco={mujoco.__version__}")
    if args.n:
        print("| robot | object | setting | n | valid | touched | self-collision | object moved | successes | CPU ms / rollout |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for pair in args.pairs.split(","):
            robot, obj = pair.split(":")
            print(random_pair(robot, obj, kws, args.n, args.seed), flush=True)
    if args.stored:
        print("\n| robot | object | stored grasps | held A | held B |\n|---|---|---|---|---|")
        stored(kws, args.fixtures)
    for root in args.runs:
        print(f"\n| run ({root}) | successes | held A | held B |\n|---|---|---|---|")
        stored_runs(kws, root)


if __name__ == "__main__":
    main()
