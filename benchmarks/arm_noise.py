"""Which physics holds a grasp under the authors' arm-target noise (JSDR): backends, MuJoCo settings, noise scales.

    python benchmarks/arm_noise.py [--pairs kuka_claw:apple,baxter_2f:gelatin_box,kuka_allegro:mug]
                                   [--grasps 3] [--trials 4] [--scales 0.25,1,2] [--seed 0] [--criterion jsdr]
                                   [--mujoco 'default:' --mujoco 'substeps4:substeps=4' ...] [--no-pybullet]

The same genomes, the pair's stored MuJoCo scripted grasps (``tests/fixtures/<robot>_grasps_mujoco.npz``,
the first ``--grasps``), are rolled out unperturbed and then ``--trials`` times per grasp under the
JSDR perturbation of ``e2r robustness`` (:func:`e2r.analysis.robustness.draw`, seed ``--seed``) with its
noise std scaled by each of ``--scales`` (1: the authors' 0.002 of each joint's half range), on
PyBullet and on one MuJoCo world per ``--mujoco NAME:CHANGES`` (``MuJoCoSettings`` keyword changes
from the defaults, as ``benchmarks/mujoco_change.py --b`` reads them; ``NAME:`` alone: the defaults).
``--criterion osdr|fdr|mdr`` compares another criterion the same way (its position and orientation
sigmas scaled too; the friction ranges are not). Printed as Markdown rows per pair and physics:
nominal successes, successes per scale, CPU seconds per rollout (``time.process_time``, world
building excluded) and its ratio to PyBullet's measured in the same run; then the peak resident
memory. The MuJoCo grasps were derived for the default settings: a setting that drops the nominal
grasps says so in its first column.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "fixtures"))
from make_fixtures import grasps_file  # noqa: E402  (the one rule for the fixture file names)
PAIRS = "kuka_claw:apple,baxter_2f:gelatin_box,kuka_allegro:mug"


def noisy(settings, robot, criterion: str, scale: float, grasps: int, trials: int, seed: int) -> list:
    """The ``criterion`` perturbations with the authors' sigmas (arm noise, object position and
    orientation) times ``scale``, ``trials`` per grasp, grasp-major (friction ranges unscaled)."""
    from e2r.analysis.robustness import draw

    s = replace(settings, joint_noise=settings.joint_noise * scale, position_sigma=settings.position_sigma * scale,
                rotation_sigma=settings.rotation_sigma * scale)
    return [draw(s, robot, seed, i, criterion, t) for i in range(grasps) for t in range(trials)]


def row(world, g: np.ndarray, robot, criterion: str, scales: list[float], trials: int, seed: int) -> tuple[str, float]:
    """The Markdown cells (nominal, then per scale) of ``world`` on genomes ``g``, and its CPU s per rollout."""
    from e2r.analysis.robustness import Settings

    t0 = time.process_time()
    nominal = int(world.evaluate(g).success.sum())
    cells, n = [], len(g)
    for s in scales:
        out = world.evaluate(np.repeat(g, trials, axis=0), noisy(Settings(), robot, criterion, s, len(g), trials, seed))
        cells.append(f"{int(out.success.sum())} / {n * trials}")
    cpu = (time.process_time() - t0) / (n + len(scales) * n * trials)
    return f"{nominal} / {n} | " + " | ".join(cells), cpu


def main() -> None:
    from mujoco_change import parse_changes

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", default=PAIRS, help="robot:object,... (default: %(default)s)")
    ap.add_argument("--grasps", type=int, default=3)
    ap.add_argument("--trials", type=int, default=4, help="noisy trials per grasp and scale")
    ap.add_argument("--scales", default="0.25,1,2", help="multiples of the authors' noise std")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--criterion", default="jsdr", choices=("jsdr", "osdr", "fdr", "mdr"),
                    help="the perturbation (default jsdr; --scales multiplies its sigmas)")
    ap.add_argument("--mujoco", action="append", default=None, metavar="NAME:CHANGES",
                    help="a MuJoCo setting (repeatable; default: 'default:' and 'substeps4:substeps=4')")
    ap.add_argument("--no-pybullet", action="store_true", help="skip the PyBullet row")
    args = ap.parse_args()
    if args.grasps < 1 or args.trials < 1:
        raise SystemExit(f"arm_noise: --grasps and --trials must be >= 1, got {args.grasps} and {args.trials}")
    try:
        scales = [float(x) for x in args.scales.split(",") if x]
    except ValueError:
        raise SystemExit(f"arm_noise: --scales {args.scales!r}: give numbers separated by commas, e.g. 0.25,1,2") from None
    variants = {}
    for item in args.mujoco or ["default:", "substeps4:substeps=4"]:
        name, sep, changes = item.partition(":")
        if not sep or not name:
            raise SystemExit(f"arm_noise: --mujoco {item!r}: write NAME:CHANGES, e.g. substeps4:substeps=4 (or default:)")
        variants[name] = parse_changes(changes)
        if "offset" in variants[name]:
            raise SystemExit(f"arm_noise: --mujoco {item!r}: offset is mujoco_change.py's pseudo-setting; give "
                             "MuJoCoSettings fields only")
    grasps = {}  # checked before any rollout
    for pair in args.pairs.split(","):
        robot, sep, obj = pair.partition(":")
        path = grasps_file(robot, "mujoco")
        if not sep or not path.is_file():
            raise SystemExit(f"arm_noise: --pairs {pair!r}: write ROBOT:OBJECT with a robot that has stored MuJoCo "
                             f"grasps ({path.name} in tests/fixtures; make_fixtures.py grasps --sim mujoco)")
        with np.load(path) as z:
            if f"{obj}_success" not in z.files:
                known = sorted(k[:-len("_success")] for k in z.files if k.endswith("_success"))
                raise SystemExit(f"arm_noise: --pairs {pair!r}: no stored grasps of object {obj!r}; "
                                 f"choose from {', '.join(known)}")
            grasps[robot, obj] = z[f"{obj}_success"][:args.grasps]

    from e2r import make_task
    from e2r.physics.mujoco import MuJoCoSettings, MuJoCoWorld

    print(f"# arm_noise: {args.criterion}, grasps {args.grasps}, trials {args.trials} per grasp and scale, seed {args.seed}")
    print("| pair | physics | nominal | " + " | ".join(f"{s:g} x sigma" for s in scales)
          + " | CPU s / rollout | x PyBullet's CPU |")
    print("|---|---|---|" + "---|" * len(scales) + "---|---|")
    for (robot, obj), g in grasps.items():
        task = make_task(robot, obj)
        worlds = [] if args.no_pybullet else [("pybullet", lambda: task.world)]
        worlds += [(f"mujoco {name}", lambda kw=kw: MuJoCoWorld(task.robot, task.object, task.sim,
                                                                 settings=MuJoCoSettings(**kw)))
                   for name, kw in variants.items()]
        base = None
        for name, build in worlds:
            w = build()
            cells, cpu = row(w, g, task.robot, args.criterion, scales, args.trials, args.seed)
            base = cpu if name == "pybullet" else base
            ratio = f"{cpu / base:.2f}" if base else "-"
            print(f"| {robot} + {obj} | {name} | {cells} | {cpu:.3f} | {ratio} |", flush=True)
            if name != "pybullet":  # the task closes its own world
                w.close()
        task.close()
    print(f"\npeak resident memory: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
