"""Is each success a grasp? ``e2r audit RUN``: every stored success (or a seeded sample) re-run and
examined with the simulator's own read-outs, as an independent reviewer would.

Per success (one row of ``audit.csv``; all of them and the totals in ``audit.json``, beside the
repertoire):

============== ==================================================================================
column         meaning
============== ==================================================================================
grasp          row of ``repertoire.npz``
reproduced     the re-run succeeds on the run's backend (a run made at another physics revision
               or success rule may not reproduce: ``reason`` says why)
reason         why the re-run fails (``ok`` when it succeeds): ``self-collision a-b`` (the
               penetrating link pairs), ``never
               touched``, ``not lifted`` (at T: on the table or floor, or below the lift
               height), ``carried by something else`` (links that are not the hand's touch it,
               e.g. the pedestal), ``dropped during the hold``
lift_mm        the object's height above its resting height after the hold (mm)
links          the robot links touching the object after the hold (PyBullet link indices)
carried        the share of the object's weight the hand carries (vertical contact force / m g)
               after the hold (1.0 for a still, held object)
squeeze        the largest contact force on the object after the hold, as a multiple of its weight
kind           ``squeeze`` (it falls when the gripper opens) or ``hook/support`` (it stays up)
pen_max_mm,    the deepest hand-object penetration, its maximum and 95th percentile over the
pen_p95_mm     samples of the hold (every control step) and of the 3 s frozen after it (every
               physics step), mm
flicker        physics steps of the frozen 3 s with no hand-object contact
spin_max       the object's largest angular speed in the closed hand over the hold and the frozen
               3 s (rad/s)
               (the frozen test, the opening and the shake run with nothing asleep: MuJoCo's
               sleeping would freeze a still object and its contacts)
frozen         still held after 3 s more, arm frozen and gripper closed
shake          still held after a wrist shake at the robot's own speed limits (the paper's
               real-robot test: the last three arm joints oscillate 0.2 rad at their velocity
               limit, 2 cycles)
other,         the outcome of the same genome on the other backend (``--sim``), and why it fails
other_reason
============== ==================================================================================

The rule of a success is :meth:`e2r.physics.base.PhysicsWorld.held`; this module only reads.
"""

from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from e2r.analysis.robustness import Settings
from e2r.errors import E2RError

FORMAT = "e2r.audit/1"
FROZEN_S = 3.0
"""s: the frozen test's duration after the hold."""
SHAKE_AMPLITUDE = Settings.shake_amplitude
"""rad: the wrist shake's amplitude, robustness's ``shake`` one (0.2 rad); its period here is set by
the wrist joints' velocity limit (:func:`shake_period`), not robustness's 2 s."""
SHAKE_CYCLES = 2
OPEN_WAIT_S = 1.0
"""s: how long the object is watched after the gripper opens."""
COLUMNS = ("grasp", "reproduced", "reason", "lift_mm", "links", "carried", "squeeze", "kind", "pen_max_mm", "pen_p95_mm",
           "flicker", "spin_max", "frozen", "shake", "other", "other_reason")


class _Watch:
    """Per-sample read-outs of the held object: deepest penetration, hand contact, angular speed."""

    def __init__(self, world) -> None:
        self.world, self.depth, self.no_hand, self.spin = world, [], 0, []
        self.hand = np.array(sorted(world.hand), np.int64)

    def sample(self, frozen: bool) -> None:
        w = self.world
        links, depth, _ = w.object_contacts()
        on_hand = np.isin(links, self.hand)
        self.depth.append(float(max(0.0, depth[on_hand].max())) if on_hand.any() else 0.0)
        self.spin.append(float(np.linalg.norm(w.object_velocity()[1])))
        if frozen:
            self.no_hand += int(not on_hand.any())


def _state(world) -> dict:
    """What the success rule sees now."""
    links = world.object_robot_links()
    return {"supported": world.object_supported(), "lifted": world.lifted(), "links": sorted(links),
            "hand_only": bool(links) and links <= world.hand, "touch": not links.isdisjoint(world.robot_spec.touch_links),
            "held": world.held()}


def _reason(out, at_T: dict | None, pairs: list | None = None) -> str:
    """Why a rollout (1-row Outcomes) is not a success; ``at_T`` the rule's view at T; ``pairs``
    the self-colliding link pairs when the rollout stopped on one."""
    if bool(out.success[0]):
        return "ok"
    if bool(out.self_collision[0]) or not bool(out.valid[0]):
        return "self-collision" + (" " + " ".join(f"{a}-{b}" for a, b in pairs) if pairs else "")
    if not bool(out.touched[0]):
        return "never touched"
    if at_T is None or at_T["supported"] or not at_T["lifted"]:
        return "not lifted"
    if not at_T["hand_only"] or not at_T["touch"]:
        return "carried by something else"
    if at_T["held"]:
        return "dropped during the hold"
    return "not lifted"


def explain_rollout(world, genome: np.ndarray, watch: _Watch | None = None):
    """Roll ``genome`` out; returns the 1-row Outcomes, the rule's view at T and the reason it is not
    a success (``ok`` when it is); the watch is sampled during the hold."""
    T = world.controller.T
    seen: dict = {}

    def hook(t: int) -> None:
        if t == T - 1:
            seen["T"] = _state(world)
        elif t >= T and watch is not None:
            watch.sample(frozen=False)

    out = world.rollout_one(genome, on_step=hook)
    pairs = world.self_collision_links() if bool(out.self_collision[0]) else None
    return out, seen.get("T"), _reason(out, seen.get("T"), pairs)


def shake_period(robot) -> float:
    """s: the period at which a :data:`SHAKE_AMPLITUDE` sine on the last three arm joints reaches the
    slowest of their velocity limits (peak speed ``2 pi A / P``)."""
    vmax = min(robot.arm_max_velocity[-3:])
    return 2.0 * math.pi * SHAKE_AMPLITUDE / vmax


def audit_grasp(world, genome: np.ndarray, other=None) -> dict:
    """The audit row of one genome (d,) on ``world`` (a PhysicsWorld), with ``other`` (a PhysicsWorld
    of another backend, or None) for the transfer column."""
    row: dict = {}
    watch = _Watch(world)
    out, _, row["reason"] = explain_rollout(world, genome, watch)
    row["reproduced"] = bool(out.success[0])
    if row["reproduced"]:
        row["lift_mm"] = round(1000 * world.lift(), 1)
        links, _, force = world.object_contacts()
        weight = world.object_dynamics()[0] * float(np.linalg.norm(world.sim.gravity))
        row["links"] = " ".join(str(x) for x in sorted(set(links.tolist())))
        hand = np.isin(links, watch.hand)
        row["carried"] = round(float(force[hand, 2].sum()) / weight, 3)
        row["squeeze"] = round(float(np.linalg.norm(force, axis=1).max(initial=0.0)) / weight, 2)
        with world.awake():  # a backend's sleeping would make a still object read 0 rad/s and no contact change
            for _ in range(int(round(FROZEN_S / world.sim.time_step))):
                world.step(1)
                watch.sample(frozen=True)
            row["frozen"] = world.held()
            row["kind"] = "hook/support" if world.release(OPEN_WAIT_S) else "squeeze"
        row["pen_max_mm"] = round(1000 * max(watch.depth, default=0.0), 2)
        row["pen_p95_mm"] = round(1000 * float(np.percentile(watch.depth, 95)) if watch.depth else 0.0, 2)
        row["flicker"] = watch.no_hand
        row["spin_max"] = round(max(watch.spin, default=0.0), 3)
        out2, _, _ = explain_rollout(world, genome)
        with world.awake():
            row["shake"] = bool(out2.success[0]) and world.shake(SHAKE_AMPLITUDE, shake_period(world.robot_spec),
                                                                 SHAKE_CYCLES, 0.0, 0.0, np.zeros((0, 3)))
    else:
        row.update(lift_mm=None, links="", carried=None, squeeze=None, kind="", pen_max_mm=None, pen_p95_mm=None, flicker=None,
                   spin_max=None, frozen=False, shake=False)
    if other is not None:
        o, _, reason = explain_rollout(other, genome)
        row["other"], row["other_reason"] = bool(o.success[0]), reason
    else:
        row["other"], row["other_reason"] = None, ""
    return row


def _counts(reasons) -> dict[str, int]:
    """How many of each reason; self-collisions of any link pairs count as one kind."""
    out: dict[str, int] = {}
    for r in reasons:
        key = "self-collision" if r.startswith("self-collision") else r
        out[key] = out.get(key, 0) + 1
    return dict(sorted(out.items()))


def totals(rows: list[dict]) -> dict:
    """Counts and medians over audit rows (the run's line in reports)."""
    ok = [r for r in rows if r["reproduced"]]
    med = lambda k: round(float(np.median([r[k] for r in ok])), 2) if ok else None  # noqa: E731
    other = [r for r in rows if r["other"] is not None]
    return {
        "audited": len(rows), "reproduced": len(ok),
        "reasons": _counts(r["reason"] for r in rows),
        "frozen": sum(bool(r["frozen"]) for r in ok), "shake": sum(bool(r["shake"]) for r in ok),
        "squeeze": sum(r["kind"] == "squeeze" for r in ok), "hook_support": sum(r["kind"] == "hook/support" for r in ok),
        "pen_max_mm_median": med("pen_max_mm"), "pen_p95_mm_median": med("pen_p95_mm"),
        "pen_over_5mm": sum(r["pen_max_mm"] > 5.0 for r in ok), "flicker_median": med("flicker"),
        "spin_max_median": med("spin_max"), "spin_over_2": sum(r["spin_max"] > 2.0 for r in ok),
        "carried_median": med("carried"),
        "other": (sum(bool(r["other"]) for r in other) if other else None),
        "other_reasons": _counts(r["other_reason"] for r in other),
    }


def _other_backend(found_on: str, sim: str | None) -> str | None:
    from e2r.physics import BACKENDS, check_backend

    if sim == "none":
        return None
    if sim is None:
        return next(b for b in BACKENDS if b != found_on)
    return check_backend(sim)


def audit(run_dir: str | Path, sample: int | None = None, seed: int = 0, sim: str | None = None,
          force: bool = False, progress: bool = False) -> dict:
    """Audit the successes of the run in ``run_dir`` (all, or ``sample`` drawn with ``seed``); writes
    ``audit.json`` and ``audit.csv`` there (refused when they exist, unless ``force``). ``sim``: the
    backend of the transfer column (default: the other one; ``"none"``: skip it). Returns the JSON
    document (``totals`` and ``rows``)."""
    from e2r.physics.task import make_task
    from e2r.runs.repertoire import load_repertoire
    from e2r.runs.rundir import read_run, warn_if_other_system

    run_dir = Path(run_dir)
    record = read_run(run_dir)
    if sample is not None and sample < 1:
        raise E2RError(f"--sample N needs N >= 1, got {sample}")
    other_name = _other_backend(record.backend, sim)
    out_json, out_csv = run_dir / "audit.json", run_dir / "audit.csv"
    if out_json.exists() and not force:
        raise E2RError(f"{out_json} exists; pass --force to audit {run_dir} again")
    rep = load_repertoire(run_dir)
    n = len(rep)
    if n == 0:
        raise E2RError(f"the repertoire in {run_dir} holds no success: nothing to audit (run longer, or pick another run)")
    if sample is not None:
        grasps = np.sort(np.random.default_rng([int(seed), 0xA0D]).choice(n, min(int(sample), n), replace=False))
    else:
        grasps = np.arange(n)
    task = make_task(record.robot, record.object, backend=record.backend)
    other = None if other_name is None else make_task(record.robot, record.object, backend=other_name)
    described = task.describe()
    stale = warn_if_other_system(run_dir, described, "its successes are")
    rows = []
    try:
        for k, g in enumerate(grasps):
            row = {"grasp": int(g), **audit_grasp(task.world, rep.genome[g], None if other is None else other.world)}
            rows.append(row)
            if progress:
                print(f"\raudit {k + 1}/{len(grasps)}", end="", file=sys.stderr, flush=True)
    finally:
        task.close()
        if other is not None:
            other.close()
    if progress:
        print(file=sys.stderr)
    from e2r.runs.storage import write_json

    doc = {"format": FORMAT, "run": str(run_dir), "robot": record.robot, "object": record.object,
           "backend": record.backend, "other_backend": other_name, "sample": sample, "seed": seed,
           "system": {k: described[k] for k in ("backend_version", "physics_revision", "success_rule")},
           "stale": stale is not None, "totals": totals(rows), "rows": rows}
    write_json(out_json, doc)
    with open(out_csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in COLUMNS})
    return doc


def load_audit(run_dir: str | Path) -> dict | None:
    """``audit.json`` of ``run_dir``, or None when there is none; E2RError when it is corrupt."""
    p = Path(run_dir) / "audit.json"
    if not p.exists():
        return None
    try:
        doc = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise E2RError(f"{p} is corrupt ({type(exc).__name__}); run e2r audit {run_dir} --force") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise E2RError(f"{p} is not an e2r audit ({FORMAT}); run e2r audit {run_dir} --force")
    return doc


__all__ = ["COLUMNS", "FORMAT", "audit", "audit_grasp", "explain_rollout", "load_audit", "shake_period", "totals"]
