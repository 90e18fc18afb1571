"""Judge a change of MuJoCo settings: the same genomes under settings A and B, outcomes and CPU time.

    python benchmarks/mujoco_change.py --b sleep=true [--a ''] [--n 200] [--seed 0]
                                       [--pairs kuka_claw:pb_mug,baxter_2f:mug,kuka_allegro:apple]
                                       [--stored] [--runs DIR ...]

``--a`` and ``--b`` are ``MuJoCoSettings`` keyword changes from the current defaults
(``name=value,...``; values parsed as Python literals, ``true``/``false`` accepted), plus one
pseudo-setting, ``offset=SIGMA``: every rollout's object is moved by a normal offset of SIGMA m
per axis after the restore (``e2r.physics.perturb.Perturbation``, seeded by the rollout's index), which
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
import re
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PAIRS = "kuka_claw:pb_mug,baxter_2f:mug,kuka_allegro:apple"


def parse_changes(text: str) -> dict:
    """``'sleep=true,sleep_tolerance=1e-4'`` -> ``{'sleep': True, 'sleep_tolerance': 0.0001}``; a
    SystemExit with one line for an unknown name or a value that is not a Python literal."""
    import dataclasses

    from e2r.physics.mujoco import MuJoCoSettings

    known = {f.name for f in dataclasses.fields(MuJoCoSettings)} | {"offset"}
    out: dict = {}
    for item in filter(None, (t.strip() for t in re.split(r",(?![^()]*\))", text))):  # not inside ( )
        name, _, value = (x.strip() for x in item.partition("="))
        if name not in known:
            raise SystemExit(f"mujoco_change: unknown setting {name!r}; give MuJoCoSettings fields "
                             f"({', '.join(sorted(known))}) as name=value")
        v = {"true": "True", "false": "False"}.get(value.lower(), value)
        try:
            out[name] = ast.literal_eval(v)
        except (ValueError, SyntaxError):
            raise SystemExit(f"mujoco_change: {item!r}: the value is not a number, true/false or a "
                             "tuple; write e.g. sleep=true or solref=(0.01,1.0)") from None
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
        from e2r.physics.perturb import Perturbation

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
    from e2r.outcome import Outcomes

    o = {k: Outcomes.concatenate(v) for k, v in outs.items()}
    rows = []
    for k in names:
        x = o[k]
        moved = x.valid & (np.linalg.norm(x.b1 - np.asarray(ws[k].info.rest_position), axis=1) > 0.01)
        rows.append(f"| {robot} | {obj} | {k} | {n} | {int(x.valid.sum())} | {int(x.touched.sum())} | "
                    f"{int(x.self_collision.sum())} | {int(moved.sum())} | {int(x.success.sum())} | "
                    f"{1000 * cpu[k] / n:.0f} |")
    a, b = names
    x, y = o[a], o[b]
    b1_same = ~x.valid | (np.linalg.norm(x.b1 - y.b1, axis=1) <= 1e-3)
    same = (x.valid == y.valid) & (x.touched == y.touched) & (x.t_touch == y.t_touch) & (x.success == y.success) & b1_same
    differ = int((~same).sum())
    rows.append(f"| {robot} | {obj} | {b} vs {a} | | differ: {differ} / {n} | | | | | CPU ratio {cpu[a] / cpu[b]:.2f}x |")
    task.close()
    return "\n".join(rows)


def held_row(label: str, ws: dict, g: np.ndarray, tot: dict) -> str:
    """A Markdown row: ``label``, the number of genomes ``g`` and how many succeed under each setting
    of ``ws``; adds those counts to ``tot`` (and the genome count to ``tot['n']``)."""
    held = {k: int(w.evaluate(g).success.sum()) for k, w in ws.items()}
    for k, v in held.items():
        tot[k] = tot.get(k, 0) + v
    tot["n"] = tot.get("n", 0) + len(g)
    return f"| {label} | {len(g)} | " + " | ".join(str(v) for v in held.values()) + " |"


def stored(kws: dict[str, dict], fixtures: Path) -> None:
    import sys

    sys.path.insert(0, str(ROOT / "tests" / "fixtures"))
    from make_fixtures import grasps_file  # the one rule for the fixture file names

    tot: dict = {}
    for robot in ("baxter_2f", "kuka_allegro", "kuka_claw"):
        with np.load(grasps_file(robot, "mujoco", fixtures)) as d:
            data = {k[:-len("_success")]: d[k] for k in d.files if k.endswith("_success")}
        for obj, g in data.items():
            if not len(g):
                continue
            task, ws = worlds(robot, obj, kws)
            print(held_row(f"{robot} | {obj}", ws, g, tot), flush=True)
            task.close()
    print(f"| all | | {tot.get('n', 0)} | " + " | ".join(str(tot.get(k, 0)) for k in kws) + " |", flush=True)


def runs(kws: dict[str, dict], root: Path) -> None:
    from stored_rollouts import stored_runs  # benchmarks/stored_rollouts.py: the same runs it replays

    tot: dict = {}
    cache: dict = {}
    for rec, rep in stored_runs(root, "**/config.json"):  # a campaign folder or run folders
        if rec.backend != "mujoco":
            continue
        key = (rec.robot, rec.object)
        if key not in cache:
            cache[key] = worlds(rec.robot, rec.object, kws)
        print(held_row(str(rec.path.relative_to(root)), cache[key][1], np.asarray(rep.genome), tot), flush=True)
    print(f"| all | {tot.get('n', 0)} | " + " | ".join(str(tot.get(k, 0)) for k in kws) + " |", flush=True)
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
        runs(kws, root)


if __name__ == "__main__":
    main()
