"""Which MuJoCo contact settings hold the scripted grasps: a sweep over ``MuJoCoSettings``.

    python benchmarks/mujoco_contact_sweep.py [--settings base,condim6,...] [--pairs ROBOT:OBJ,...]
                                              [--cache /tmp/e2r_sweep_plans.npz] [--list]

For every robot x object pair (default: the 18 of the built-in packs) the candidates are the
scripted IK grasps of ``tests/fixtures/make_fixtures.py`` (``plans``: all of them, not stopping at
the first successes; IK on the PyBullet model, computed once and cached in ``--cache``) plus the
pair's stored PyBullet successes (``tests/fixtures/<robot>_grasps.npz``). For each named setting
(``SETTINGS`` below: ``MuJoCoSettings`` keyword changes from ``REV1``, the settings of physics
revision 1; revision 2's defaults are ``noslip10_solref_0085_condim4_pack``) every
candidate is rolled out on MuJoCo, and a candidate counts as held as ``make_fixtures.py grasps``
counts it (success and lift > 5 cm). Printed per setting, as a Markdown row: pairs with at least
one held candidate (the fixture goal: PyBullet has 17 / 18), held candidates in all, the pairs
without one, and MuJoCo's simulated seconds per CPU second over all those rollouts
(``time.process_time``; world building excluded).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "fixtures"))
from make_fixtures import grasps_file  # noqa: E402  (the one rule for the fixture file names)

ROBOTS = ("baxter_2f", "kuka_allegro", "kuka_claw")
OBJECTS = ("apple", "chips_can", "gelatin_box", "mug", "power_drill", "pb_mug")

REV1 = dict(condim=4, spin_rolling="fixed", torsional_friction=0.03, rolling_friction=0.0, noslip_iterations=0,
            solref=(0.02, 1.0), solimp=(0.9, 0.95, 0.001, 0.5, 2.0), impratio=1.0, substeps=1, contact_margin=0.0,
            sleep=False)
"""The MuJoCo settings of physics revision 1 (condim 4, torsional 0.03 m on every contact of the
object, MuJoCo's default solref/solimp, no noslip): every named setting below changes these."""

REV2 = dict(noslip_iterations=10, solref=(0.0085, 1.0), condim=4, spin_rolling="pack")
"""Revision 2's changes from revision 1 (its defaults)."""

SETTINGS: dict[str, dict] = {
    "rev1": {},
    # condim 6 with PyBullet's combined spinning and rolling coefficients (the pack's, x the link's friction)
    "condim6_pack": dict(condim=6, spin_rolling="pack"),
    "condim6_pack_x3": dict(condim=6, spin_rolling="pack", spin_rolling_scale=3.0),
    "condim6_pack_x10": dict(condim=6, spin_rolling="pack", spin_rolling_scale=10.0),
    "condim6_fixed": dict(condim=6, spin_rolling="fixed", torsional_friction=0.03, rolling_friction=0.003),
    "impratio10": dict(impratio=10.0),
    "impratio100": dict(impratio=100.0),
    "noslip10": dict(noslip_iterations=10),
    "solref01": dict(solref=(0.01, 1.0)),
    "solimp_hard": dict(solimp=(0.95, 0.99, 0.001, 0.5, 2.0)),
    "solimp_soft": dict(solimp=(0.8, 0.95, 0.005, 0.5, 2.0)),
    "margin1mm": dict(contact_margin=0.001),
    "substeps2": dict(substeps=2),
    "noslip20": dict(noslip_iterations=20),
    "noslip50": dict(noslip_iterations=50),
    "noslip10_impratio10": dict(noslip_iterations=10, impratio=10.0),
    "noslip20_impratio10": dict(noslip_iterations=20, impratio=10.0),
    "noslip10_condim6_pack": dict(noslip_iterations=10, condim=6, spin_rolling="pack"),
    "noslip20_condim6_pack": dict(noslip_iterations=20, condim=6, spin_rolling="pack"),
    "noslip10_solref01": dict(noslip_iterations=10, solref=(0.01, 1.0)),
    "noslip10_solimp_hard": dict(noslip_iterations=10, solimp=(0.95, 0.99, 0.001, 0.5, 2.0)),
    "noslip10_condim6_pack_x3": dict(noslip_iterations=10, condim=6, spin_rolling="pack", spin_rolling_scale=3.0),
    "noslip10_iter100": dict(noslip_iterations=10, iterations=100, ls_iterations=50),
    "noslip10_solref_damp2": dict(noslip_iterations=10, solref=(0.02, 2.0)),
    "noslip10_solref_0085": dict(noslip_iterations=10, solref=(0.0085, 1.0)),
    "noslip10_margin1mm": dict(noslip_iterations=10, contact_margin=0.001),
    "noslip10_solref_0085_condim6_pack": dict(noslip_iterations=10, solref=(0.0085, 1.0), condim=6,
                                              spin_rolling="pack"),
    "noslip30_solref_0085": dict(noslip_iterations=30, solref=(0.0085, 1.0)),
    "noslip10_solref_0085_solimp_hard": dict(noslip_iterations=10, solref=(0.0085, 1.0),
                                             solimp=(0.95, 0.99, 0.001, 0.5, 2.0)),
    "noslip10_solref_0085_tors01": dict(noslip_iterations=10, solref=(0.0085, 1.0), torsional_friction=0.1),
    "noslip10_solref_0085_condim4_pack": REV2,
    "noslip5_solref_0085": dict(noslip_iterations=5, solref=(0.0085, 1.0)),
    "noslip10_solref_0085_tol1e-6": dict(noslip_iterations=10, solref=(0.0085, 1.0), tolerance=1e-6),
    "noslip20_impratio10_condim6_pack": dict(noslip_iterations=20, impratio=10.0, condim=6, spin_rolling="pack"),
    # revision 2 at coarser MuJoCo timesteps (stride: PyBullet steps of 1/240 s per MuJoCo step);
    # MuJoCo keeps a solref time constant at >= 2 timesteps, so 0.0085 s acts as 2 x stride / 240 s
    "rev2_stride2": dict(REV2, stride=2),
    "rev2_stride2_noslip20": dict(REV2, stride=2, noslip_iterations=20),
    "rev2_stride2_impratio10": dict(REV2, stride=2, impratio=10.0),
    "rev2_stride4": dict(REV2, stride=4),
    "rev2_stride2_norefsafe": dict(REV2, stride=2, refsafe=False),
    "rev2_stride2_norefsafe_solref017": dict(REV2, stride=2, refsafe=False, solref=(0.017, 1.0)),
    # physics revision 4: revision 2's contact settings (3's self-collision pairs are code) and sleeping
    "rev4_sleep": dict(REV2, sleep=True),
    "rev4_sleep_tol1e-4": dict(REV2, sleep=True, sleep_tolerance=1e-4),
}


def candidates(cache: Path, pairs: list[tuple[str, str]]) -> dict[str, np.ndarray]:
    """(n, d) candidate genomes per pair ``robot:object``, from ``cache`` or computed (PyBullet IK)."""
    have: dict[str, np.ndarray] = {}
    if cache.exists():
        with np.load(cache) as z:
            have = {k: z[k] for k in z.files}
    missing = [p for p in pairs if f"{p[0]}:{p[1]}" not in have]
    if missing:
        from make_fixtures import plans

        from e2r import make_task

        for robot, obj in missing:
            task = make_task(robot, obj)
            g = [x for _, genomes in plans(robot, obj, task) for x in genomes]
            with np.load(grasps_file(robot)) as z:
                stored = z[f"{obj}_success"]
            have[f"{robot}:{obj}"] = np.concatenate([np.array(g).reshape(-1, task.genome_dim), stored])
            task.close()
            print(f"# {robot} + {obj}: {len(have[f'{robot}:{obj}'])} candidates", file=sys.stderr, flush=True)
        np.savez(cache, **have)
    return {f"{r}:{o}": have[f"{r}:{o}"] for r, o in pairs}


def run_setting(name: str, kw: dict, cands: dict[str, np.ndarray]) -> dict:
    from e2r import make_task
    from e2r.physics.mujoco import MuJoCoSettings, MuJoCoWorld

    st = MuJoCoSettings(**{**REV1, **kw})
    held, n_held, cpu, sim_s, failed = [], 0, 0.0, 0.0, []
    for key, g in cands.items():
        robot, obj = key.split(":")
        task = make_task(robot, obj)
        try:
            w = MuJoCoWorld(task.robot, task.object, task.sim, settings=st)
        except Exception as exc:  # a setting under which an object does not settle: reported, not fatal
            failed.append(f"{key} ({type(exc).__name__}: {str(exc)[:60]})")
            continue
        t0 = time.process_time()
        out = w.evaluate(g)
        cpu += time.process_time() - t0
        steps = np.where(out.valid, w.controller.T * w.robot_spec.sim_steps_per_control, 0)
        steps = steps + np.where(out.success, w._hold_steps, 0)  # held rollouts also run the hold
        sim_s += float(steps.sum()) * w.sim.time_step
        ok = out.success & (out.lift > 0.05)
        n_held += int(ok.sum())
        if ok.any():
            held.append(key)
        w.close()
    return {"name": name, "held_pairs": held, "held": n_held, "n": int(sum(len(g) for g in cands.values())),
            "rate": sim_s / cpu if cpu else float("nan"), "failed": failed, "kw": kw}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--settings", default=",".join(SETTINGS), help="comma-separated names of SETTINGS")
    ap.add_argument("--pairs", default=None, help="ROBOT:OBJECT,... (default: all 18)")
    ap.add_argument("--cache", default="/tmp/e2r_sweep_plans.npz", help="candidate genomes (PyBullet IK) cache")
    ap.add_argument("--list", action="store_true", help="print the named settings and exit")
    args = ap.parse_args()
    if args.list:
        for k, v in SETTINGS.items():
            print(f"{k}: {v}")
        return
    pairs = ([tuple(p.split(":")) for p in args.pairs.split(",")] if args.pairs
             else [(r, o) for r in ROBOTS for o in OBJECTS])
    names = args.settings.split(",")
    unknown = [n for n in names if n not in SETTINGS]
    if unknown:
        raise SystemExit(f"unknown setting(s) {', '.join(unknown)}; choose from {', '.join(SETTINGS)}")
    cands = candidates(Path(args.cache), pairs)
    import mujoco

    print(f"# mujoco_contact_sweep mujoco={mujoco.__version__} pairs={len(pairs)} "
          f"candidates={sum(len(g) for g in cands.values())}")
    print("| setting | MuJoCoSettings changes | pairs with a held grasp | held / candidates | pairs without | "
          "MuJoCo sim s / CPU s |")
    print("|---|---|---|---|---|---|")
    all_keys = set(cands)
    for name in names:
        r = run_setting(name, SETTINGS[name], cands)
        without = sorted(all_keys - set(r["held_pairs"]))
        kw = ", ".join(f"{k}={v}" for k, v in r["kw"].items()) or "(revision 1)"
        miss = ", ".join(without) + (("; not built: " + "; ".join(r["failed"])) if r["failed"] else "")
        print(f"| {name} | {kw} | {len(r['held_pairs'])} / {len(cands)} | {r['held']} / {r['n']} | {miss or '-'} | "
              f"{r['rate']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
