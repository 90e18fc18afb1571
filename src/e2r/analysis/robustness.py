"""Which grasps would survive reality: per-grasp robustness scores (``e2r robustness``).

Every stored success of a run is re-evaluated under perturbations (:mod:`e2r.physics.perturb`); a
criterion's score is the fraction of its trials that still succeed, with a 95 % Wilson interval.

======== ======= ===============================================================================
name     trials  one trial (defaults from the authors' ``qd_grasp/utils/constants.py``)
======== ======= ===============================================================================
osdr     200     object pose: x, y offsets ~ N(0, 5 mm), roll/pitch/yaw offsets ~ N(0, 0.2 deg)
jsdr     200     arm targets: Gaussian noise at every control step, std 0.002 of each joint's
                 half range (the authors' 0.002 on actions normalised to [-1, 1])
fdr      50      object friction: rolling ~ U[0.01, 0.04], spinning ~ U[0.1, 0.4]
mdr      100     osdr + jsdr + fdr together
shake    1       after the hold: a wrist shake, then pulls of 1 x the object's weight along
                 +-x, +-y, +-z; passes when the object is still held after every phase
open     1       after the hold the gripper opens: passes when the object falls (a squeeze
                 grasp); it stays up for a hook or a support grasp
======== ======= ===============================================================================

``shake`` and ``open`` trial 0 is the unperturbed grasp; their later trials add an ``mdr``
perturbation. A trial's perturbation is drawn from ``numpy.random.default_rng([seed, grasp,
criterion, trial])``: results do not depend on the order, the batching or the worker count, and a
criterion's trials can be extended later (trial ``t`` is the same whatever the total).

Files, beside the repertoire (``DIR``), readable without e2r:

* ``robustness.npz`` (numpy, no pickle; ``m`` evaluated grasps): ``grasp_index`` (m,) i8 (rows of
  ``repertoire.npz``); per criterion ``c``: ``c_trials`` (m, N_c) i1 (1 pass, 0 fail, -1 not run
  yet), ``c_k``, ``c_n`` (m,) i8 (passes, trials run), ``c_score``, ``c_lo``, ``c_hi`` (m,) f8
  (fraction and its Wilson interval; NaN before any trial); ``osdr_weighted`` (m,) f8: the authors'
  own OSDR number, the sum over successful trials of the offset's norm (m).
* ``robustness.json``: the format version, seed, trials, settings, physics version and a summary.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from e2r.errors import E2RError
from e2r.physics.perturb import Perturbation, empty_perturbed
from e2r.runs.scores import FORMAT, Robustness, load_robustness  # noqa: F401 (re-exported)
from e2r.runs.scores import paths as _paths
from e2r.runs.storage import write_json

log = logging.getLogger(__name__)

CRITERIA: tuple[str, ...] = ("osdr", "jsdr", "fdr", "mdr", "shake", "open")
CRITERION_ID = {c: i for i, c in enumerate(CRITERIA)}
DEFAULT_TRIALS = {"osdr": 200, "jsdr": 200, "fdr": 50, "mdr": 100, "shake": 1, "open": 1}
"""The authors' trial counts (N_NOISY_TARGETS, N_NOISY_JOINTS_DEPLOYEMENTS, N_NOISY_DYNAMICS_DEPLOYEMENTS,
N_NOISY_MIXTURE); one for the deterministic shake and open tests."""
ARM_NOISE = ("jsdr", "mdr")
"""The perturbations that add the arm-target noise (see :func:`drawn_as` for shake and open)."""
ROBUST = 0.8
"""A grasp whose score is at or above this is called robust (reports, ``e2r select``)."""
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Settings:
    """Perturbation magnitudes (the authors' by default) and the post-hold tests' parameters."""

    position_sigma: float = 0.005
    """m: std of the object's x and y offsets (OBJ_STATE_DR_INIT_POS_VARIANCE_IN_M)."""
    rotation_sigma: float = math.radians(0.2)
    """rad: std of the object's roll, pitch and yaw offsets (OBJ_STATE_DR_INIT_ORIENT_EULER_VARIANCE_IN_DEG)."""
    joint_noise: float = 0.002
    """Std of the arm-target noise as a fraction of each joint's half range (NOISE_JOINT_STATES_SIGMA)."""
    rolling_friction: tuple[float, float] = (0.01, 0.04)
    spinning_friction: tuple[float, float] = (0.1, 0.4)
    shake_amplitude: float = 0.2
    """rad: wrist oscillation amplitude (the last three arm joints)."""
    shake_period_s: float = 2.0
    shake_cycles: int = 1
    pull: float = 1.0
    """Pull force as a multiple of the object's weight."""
    pull_s: float = 0.3
    """s: duration of each pull."""
    release_s: float = 1.0
    """s: wait after opening the gripper (``open``)."""

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


PULL_DIRECTIONS = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], np.float64)


def trial_rng(seed: int, grasp: int, criterion: str, trial: int) -> np.random.Generator:
    """The generator of one trial: depends on (seed, repertoire row, criterion, trial) only."""
    return np.random.default_rng([int(seed), int(grasp), CRITERION_ID[criterion], int(trial)])


def drawn_as(criterion: str, trial: int) -> str | None:
    """The perturbation trial ``trial`` of ``criterion`` draws: the criterion's own, for ``shake``
    and ``open`` none on trial 0 (the unperturbed grasp) and ``mdr``'s on the others."""
    if criterion in ("shake", "open"):
        return None if trial == 0 else "mdr"
    return criterion


def draw(settings: Settings, robot, seed: int, grasp: int, criterion: str, trial: int) -> Perturbation | None:
    """The perturbation of trial ``trial`` of ``criterion`` on repertoire row ``grasp`` (None: unperturbed).

    ``robot`` is the :class:`e2r.assets.specs.RobotSpec` (its joint ranges scale the arm noise).
    """
    criterion_draw = drawn_as(criterion, trial)
    if criterion_draw is None:
        return None
    rng = trial_rng(seed, grasp, criterion, trial)
    kw: dict = {}
    if criterion_draw in ("osdr", "mdr"):
        xy = rng.normal(0.0, settings.position_sigma, 2)
        kw["object_offset"] = (float(xy[0]), float(xy[1]), 0.0)
        kw["object_rotation"] = tuple(float(v) for v in rng.normal(0.0, settings.rotation_sigma, 3))
    if criterion_draw in ARM_NOISE:
        half = (np.asarray(robot.arm_upper) - np.asarray(robot.arm_lower)) / 2.0
        kw["arm_noise"] = tuple(float(v) for v in settings.joint_noise * half)
        kw["noise_seed"] = int(rng.integers(0, 2**31 - 1))
    if criterion_draw in ("fdr", "mdr"):
        kw["rolling_friction"] = float(rng.uniform(*settings.rolling_friction))
        kw["spinning_friction"] = float(rng.uniform(*settings.spinning_friction))
    return Perturbation(**kw)


def verdict(criterion: str, success: bool, post_hold: int) -> int:
    """1 when a trial passes ``criterion``, else 0 (see the module table)."""
    if criterion == "shake":
        return int(bool(success) and post_hold == 1)
    if criterion == "open":
        return int(bool(success) and post_hold == 0)
    return int(bool(success))


# ----------------------------------------------------------------------------------------------
# trials through the executors


class _JobController:
    """What the executors need of a controller: ``check`` of job rows and the episode length ``T``.

    A job row (d + 3,) is a genome followed by (criterion id, repertoire row, trial) as floats.
    """

    def __init__(self, controller) -> None:
        self._c = controller
        self.T = controller.T

    def check(self, rows: np.ndarray) -> np.ndarray:
        rows = np.asarray(rows, np.float64)
        if rows.ndim == 1:
            rows = rows[None]
        d = self._c.genome_dim
        if rows.ndim != 2 or rows.shape[1] != d + 3:
            raise E2RError(f"robustness jobs must be (n, {d + 3}) rows (genome + criterion, grasp, trial), "
                           f"got shape {rows.shape}")
        out = rows.copy()
        out[:, :d] = self._c.check(rows[:, :d])
        return out


@dataclass
class RobustnessTask:
    """A picklable task whose "genomes" are job rows (see :class:`_JobController`): the executors
    run robustness trials as they run rollouts. ``evaluate`` returns
    :class:`e2r.physics.perturb.PerturbedOutcomes` whose ``post_hold`` holds the shake/open verdicts."""

    task: object
    settings: Settings = field(default_factory=Settings)
    seed: int = 0

    def __post_init__(self) -> None:
        self.controller = _JobController(self.task.controller)

    @property
    def world(self):
        """The process's world (built on first use), as for a :class:`e2r.physics.task.GraspTask`."""
        return self.task.world

    def empty_outcomes(self, n: int, episode_steps: int):
        return empty_perturbed(n, episode_steps)

    def evaluate(self, rows: np.ndarray):
        rows = self.controller.check(rows)
        d = self.task.genome_dim
        world = self.task.world
        s = self.settings
        parts = []
        for row in rows:
            crit = CRITERIA[int(row[d])]
            grasp, trial = int(row[d + 1]), int(row[d + 2])
            p = draw(s, self.task.robot, self.seed, grasp, crit, trial)
            one = world.evaluate(row[None, :d], [p])
            if one.success[0] and crit == "shake":
                one.post_hold[0] = int(world.shake(s.shake_amplitude, s.shake_period_s, s.shake_cycles, s.pull,
                                                   s.pull_s, PULL_DIRECTIONS))
            elif one.success[0] and crit == "open":
                one.post_hold[0] = int(world.release(s.release_s))
            parts.append(one)
        if not parts:
            return empty_perturbed(0, self.controller.T)
        return type(parts[0]).concatenate(parts)

    def close(self) -> None:
        self.task.close()

    def __getstate__(self) -> dict:
        return {"task": self.task, "settings": self.settings, "seed": self.seed}

    def __setstate__(self, state: dict) -> None:
        self.task, self.settings, self.seed = state["task"], state["settings"], state["seed"]
        self.__post_init__()


# ----------------------------------------------------------------------------------------------
# the file


def _summaries(trials: np.ndarray) -> dict[str, np.ndarray]:
    """Per-grasp k, n, score and Wilson bounds from a (m, N) verdict matrix (-1: not run)."""
    k = (trials == 1).sum(axis=1).astype(np.int64)
    n = (trials >= 0).sum(axis=1).astype(np.int64)
    score = np.where(n > 0, k / np.maximum(n, 1), np.nan)
    lo, hi = np.full(len(k), np.nan), np.full(len(k), np.nan)
    if len(k):
        from e2r.metrics import wilson_interval

        for i in np.flatnonzero(n > 0):
            lo[i], hi[i] = wilson_interval(int(k[i]), int(n[i]), CONFIDENCE)
    return {"k": k, "n": n, "score": score, "lo": lo, "hi": hi}


def draw_keys(rep) -> np.ndarray:
    """(n,) int64: the key of each repertoire row's perturbation draws, its row in the repertoire
    of the run that found it. A selection (``e2r select``) records its rows' keys as
    ``source_rows`` so that its grasps draw what they drew in their run: scores made before and
    after a selection can be extended and compared trial by trial."""
    keys = rep.meta.get("source_rows")
    if keys is not None and len(keys) == len(rep):
        return np.asarray(keys, np.int64)
    return np.arange(len(rep), dtype=np.int64)


def _osdr_weighted(trials: np.ndarray, settings: Settings, robot, seed: int, grasps: np.ndarray) -> np.ndarray:
    """The authors' OSDR value: sum over successful trials of the offset's norm (m)."""
    out = np.zeros(len(grasps))
    for i, g in enumerate(grasps):
        for t in np.flatnonzero(trials[i] == 1):
            off = draw(settings, robot, seed, int(g), "osdr", int(t)).object_offset
            out[i] += math.hypot(off[0], off[1])
    return out


def _save(run_dir: Path, grasps: np.ndarray, trials: dict[str, np.ndarray], meta: dict, extra: dict) -> None:
    arrays: dict[str, np.ndarray] = {"grasp_index": np.asarray(grasps, np.int64)}
    summary = {}
    for c, m in trials.items():
        arrays[f"{c}_trials"] = m.astype(np.int8)
        s = _summaries(m)
        for key, v in s.items():
            arrays[f"{c}_{key}"] = v
        done = s["n"] > 0
        summary[c] = {"grasps": int(done.sum()), "trials_run": int(s["n"].sum()),
                      "mean_score": float(np.mean(s["score"][done])) if done.any() else None,
                      f"share_at_or_above_{ROBUST}": float(np.mean(s["score"][done] >= ROBUST)) if done.any() else None,
                      "complete": bool((m >= 0).all())}
    arrays.update(extra)
    npz_path, json_path = _paths(run_dir)
    tmp = npz_path.with_name(npz_path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    tmp.replace(npz_path)
    write_json(json_path, {**meta, "summary": summary})


# ----------------------------------------------------------------------------------------------
# e2r robustness


def parse_trials(text: str | None, criteria: list[str]) -> dict[str, int]:
    """``--trials``: None (the authors' counts), ``N`` (every criterion) or ``name=N,...``."""
    out = {c: DEFAULT_TRIALS[c] for c in criteria}
    if text is None:
        return out
    text = str(text).strip()
    try:
        if "=" not in text:
            n = int(text)
            out = {c: n for c in criteria}
        else:
            for item in text.split(","):
                name, v = item.split("=", 1)
                name = name.strip()
                if name not in out:
                    raise E2RError(f"--trials names {name!r}, which is not among --criteria ({', '.join(criteria)})")
                out[name] = int(v)
    except ValueError:
        raise E2RError(f"--trials expects N or NAME=N,... (e.g. osdr=20,mdr=10), got {text!r}") from None
    bad = {c: n for c, n in out.items() if n < 1}
    if bad:
        raise E2RError(f"--trials must be >= 1 per criterion, got {bad}")
    return out


def parse_criteria(text: str | list[str] | None) -> list[str]:
    """``--criteria``: comma-separated names from :data:`CRITERIA` (default: all)."""
    if text is None:
        return list(CRITERIA)
    names = [t.strip().lower() for t in (text.split(",") if isinstance(text, str) else text) if t.strip()]
    unknown = [n for n in names if n not in CRITERIA]
    if unknown or not names:
        raise E2RError(f"unknown criterion {', '.join(unknown) or '(none given)'}; choose from {', '.join(CRITERIA)}")
    return list(dict.fromkeys(names))


def _physics_version(task) -> dict:
    from e2r.physics.base import SUCCESS_RULE
    from e2r.physics.task import backend_version, physics_revision

    return {"backend": task.backend, "version": backend_version(task.backend), "sim": task.sim.to_dict(),
            "physics_revision": physics_revision(task.backend), "success_rule": SUCCESS_RULE}


def _changed(then, now) -> str:
    """``then`` -> ``now`` for a setting; of dicts, only the entries that differ."""
    if isinstance(then, dict) and isinstance(now, dict):
        keys = [k for k in dict.fromkeys([*then, *now]) if then.get(k) != now.get(k)]
        return ", ".join(f"{k} {then.get(k)!r} -> {now.get(k)!r}" for k in keys)
    return f"{then!r} -> {now!r}"


def arm_noise_note(backend: str, trials: dict[str, int]) -> str | None:
    """One line for stderr when ``trials`` (criterion -> trials) will add the arm-target noise on
    MuJoCo (``jsdr``, ``mdr``, and the perturbed ``shake`` / ``open`` trials after the first): there a
    grasp is far more fragile under that noise than on PyBullet, because of the 1/240 s step
    (docs/robustness.md, "Arm noise and the time step"). None otherwise."""
    if backend != "mujoco":
        return None
    noisy = [c for c, n in trials.items() if drawn_as(c, int(n) - 1) in ARM_NOISE]  # the last trial: noisy if any is
    if not noisy:
        return None
    verb = "adds" if len(noisy) == 1 else "add"
    return (f"e2r: note: {', '.join(noisy)} {verb} the authors' arm-target noise, under which grasps are far more "
            "fragile on MuJoCo (1/240 s steps) than on PyBullet (docs/robustness.md, 'Arm noise and the time "
            "step'); add --sim pybullet to score them on the reference simulator")


def run_backend(run_dir: Path) -> str | None:
    """The physics backend a run used (its config.json), None when it has no readable one."""
    from e2r.runs.rundir import read_run

    try:
        return read_run(run_dir).backend
    except E2RError:
        return None


def robustness(run_dir: str | Path, criteria: list[str] | str | None = None, trials: dict[str, int] | str | int | None = None,
               seed: int = 0, sample: int | None = None, executor: str | None = None, workers: int = 1,
               scheduler: str | None = None, chunk_size: int | None = None, force: bool = False,
               batch: int | None = None, settings: Settings | None = None, progress: bool = False,
               max_batches: int | None = None, backend: str | None = None) -> dict:
    """Score the successes of the run in ``run_dir``; writes ``robustness.npz`` / ``.json`` there.

    Resumes what an earlier call with the same seed, sample and settings left (trials can be
    added: a larger ``trials``, or new criteria); ``force`` starts again. Results are saved after
    every ``batch`` trials (default 32 per worker). ``max_batches`` stops after that many batches
    (for tests of the resume). ``backend``: the physics backend (default: the run's, else PyBullet);
    scores of different backends or physics versions are never mixed in one file. Returns the JSON
    summary.
    """
    from e2r.runs.executors import check_executor_args, make_executor
    from e2r.runs.repertoire import load_repertoire
    from e2r.physics.task import make_task

    check_executor_args(executor, workers, chunk_size)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise E2RError(f"--seed must be a non-negative integer (the perturbations' seed), got {seed}")
    run_dir = Path(run_dir)
    crits = parse_criteria(criteria)
    if isinstance(trials, int) and not isinstance(trials, bool):
        trials = str(trials)
    want = trials if isinstance(trials, dict) else parse_trials(trials, crits)
    if any(int(n) < 1 for n in want.values()):
        raise E2RError(f"--trials must be >= 1 per criterion, got {want}")
    rep = load_repertoire(run_dir)
    n_rep = len(rep)
    if n_rep == 0:
        raise E2RError(f"the repertoire in {run_dir} holds no success: nothing to re-evaluate (run longer, or pick "
                       "another run)")
    robot, obj = rep.meta.get("robot"), rep.meta.get("object")
    if not robot or not obj:
        raise E2RError(f"{run_dir}/repertoire.json names no robot/object; rerun the run with e2r run --force")
    if sample is not None:
        if sample < 1:
            raise E2RError(f"--sample K needs K >= 1, got {sample}")
        k = min(int(sample), n_rep)
        grasps = np.sort(np.random.default_rng([int(seed), 0x5A3]).choice(n_rep, k, replace=False))
    else:
        grasps = np.arange(n_rep)
    s = settings or Settings()
    from e2r.runs.rundir import warn_if_other_system

    found_on = run_backend(run_dir)
    task = make_task(robot, obj, backend=backend or found_on)
    if found_on and task.backend != found_on:  # asked for: a transfer score, not a mistake to warn about
        print(f"e2r: note: {run_dir} was found on {found_on} and is scored on {task.backend}: a grasp that does not "
              f"hold there unperturbed fails its trials (a {found_on}-to-{task.backend} transfer score)", file=sys.stderr)
    else:
        warn_if_other_system(run_dir, task.describe(), "its successes are")
    meta = {"format": FORMAT, "robot": robot, "object": obj, "seed": int(seed), "sample": sample,
            "repertoire_n": n_rep, "settings": s.to_dict(), "physics": _physics_version(task),
            "confidence": CONFIDENCE, "robust_threshold": ROBUST,
            "verdicts": {"osdr/jsdr/fdr/mdr": "1: the perturbed rollout is a success",
                         "shake": "1: success and still held after the shake and the pulls",
                         "open": "1: success and the object fell when the gripper opened (squeeze grasp); "
                                 "0: it stayed up (hook or support) or the trial failed"}}
    meta = json.loads(json.dumps(meta))
    old = None if force else load_robustness(run_dir)
    matrices: dict[str, np.ndarray] = {}
    if old is not None:
        for key in ("robot", "object", "seed", "sample", "settings", "physics"):
            then = old.meta.get(key)
            if then != meta[key]:
                hint = "pass the same settings"
                if key == "physics" and isinstance(then, dict) and then.get("backend") != meta[key]["backend"]:
                    hint = f"pass --sim {then.get('backend')} to extend them"
                raise E2RError(f"{run_dir}/robustness.json was made with another {key} ({_changed(then, meta[key])}); "
                               f"results cannot be mixed: {hint}, or --force to start again")
        if not np.array_equal(old.grasp_index, grasps):
            raise E2RError(f"{run_dir}/robustness.json covers other grasps (the repertoire changed?); use --force")
        for c in old.meta.get("trials", {}):
            matrices[c] = np.asarray(old.arrays[f"{c}_trials"], np.int8)
    note = arm_noise_note(task.backend, want)
    if note:
        print(note, file=sys.stderr)
    for c in crits:  # new criteria, and more trials of old ones
        m = matrices.get(c, np.full((len(grasps), 0), -1, np.int8))
        if m.shape[1] < want[c]:
            m = np.hstack([m, np.full((len(grasps), want[c] - m.shape[1]), -1, np.int8)])
        matrices[c] = m
    meta["trials"] = {c: int(m.shape[1]) for c, m in matrices.items()}
    meta = json.loads(json.dumps(meta))  # as it reads back (tuples become lists), to compare on resume
    # pending jobs, grasp-major so that partial results cover whole grasps first
    jobs = [(c, i, t) for i in range(len(grasps)) for c in crits for t in range(want[c]) if matrices[c][i, t] < 0]
    genomes = np.asarray(rep.genome, np.float64)
    d = genomes.shape[1]
    keys = draw_keys(rep)
    rtask = RobustnessTask(task, s, int(seed))
    t0, cpu0 = time.perf_counter(), time.process_time()
    done = 0
    size = batch or 32 * max(1, workers)
    ex = make_executor(rtask, executor, workers, scheduler, chunk_size) if jobs else None
    try:
        for b, a in enumerate(range(0, len(jobs), size)):
            if max_batches is not None and b >= max_batches:
                break
            part = jobs[a : a + size]
            rows = np.zeros((len(part), d + 3))
            for j, (c, i, t) in enumerate(part):
                rows[j, :d] = genomes[grasps[i]]
                rows[j, d:] = (CRITERION_ID[c], keys[grasps[i]], t)
            out = ex.evaluate(rows)
            for j, (c, i, t) in enumerate(part):
                matrices[c][i, t] = verdict(c, bool(out.success[j]), int(out.post_hold[j]))
            done += len(part)
            _save(run_dir, grasps, matrices, meta, {})  # partial: the derived osdr_weighted comes at the end
            if progress:
                el = time.perf_counter() - t0
                print(f"\re2r robustness: {done}/{len(jobs)} trials, {done / max(el, 1e-9):.2f} trials/s",
                      end="", file=sys.stderr, flush=True)
    finally:
        if ex is not None:
            ex.close()
        if progress and jobs:
            print(file=sys.stderr)
    _save(run_dir, grasps, matrices, meta, _extra(matrices, s, task.robot, seed, keys[grasps]))
    wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
    doc = json.loads(_paths(run_dir)[1].read_text())
    return {"out": str(_paths(run_dir)[0]), "trials_run_now": done, "trials_pending": len(jobs) - done,
            "wall_s": round(wall, 3), "trials_per_s": round(done / wall, 3) if done and wall > 0 else None,
            "main_process_cpu_s": round(cpu, 3), "summary": doc["summary"]}


def _extra(matrices: dict[str, np.ndarray], s: Settings, robot, seed: int, grasps: np.ndarray) -> dict:
    if "osdr" not in matrices:
        return {}
    return {"osdr_weighted": _osdr_weighted(matrices["osdr"], s, robot, seed, grasps)}


# ----------------------------------------------------------------------------------------------
# e2r select

POSITION_SCALE = 0.1
"""m: end-effector positions (b2, b4) are divided by this in the selection's distance."""
CONTACT_SCALE = 0.05
"""m: contact points (object frame) are divided by this in the selection's distance."""


def selection_features(rep) -> np.ndarray:
    """(n, 17) features of the approach and the prehension of every success: b2 and b4 (end-effector
    positions at touch and at T/2) / :data:`POSITION_SCALE`, b3 and b5 (orientations, canonical
    quaternions, unitless) and the first contact point / :data:`CONTACT_SCALE`. NaN becomes 0."""
    parts = [np.asarray(rep.b2, float) / POSITION_SCALE, np.asarray(rep.b3, float),
             np.asarray(rep.b4, float) / POSITION_SCALE, np.asarray(rep.b5, float),
             np.asarray(rep.contact_point, float) / CONTACT_SCALE]
    return np.nan_to_num(np.hstack([p.reshape(len(rep), -1) for p in parts]), nan=0.0)


def farthest_point_sampling(x: np.ndarray, k: int, first: int = 0) -> np.ndarray:
    """Indices of ``k`` rows of ``x`` (n, f): ``first``, then each time the row farthest (Euclidean)
    from those already picked (ties: the lowest index). Deterministic."""
    n = len(x)
    k = min(int(k), n)
    if k <= 0:
        return np.zeros(0, np.int64)
    picked = [int(first)]
    dist = np.linalg.norm(x - x[first], axis=1)
    for _ in range(k - 1):
        dist[picked] = -1.0
        j = int(np.argmax(dist))
        picked.append(j)
        dist = np.minimum(dist, np.linalg.norm(x - x[j], axis=1))
    return np.asarray(picked, np.int64)


SELECTION_FILES = ("repertoire.npz", "repertoire.json", "config.json", "summary.json", "robustness.npz",
                   "robustness.json", "selection.json")
"""What :func:`select` writes into its ``--out``."""


def select(run_dir: str | Path, k: int, out: str | Path, min_robustness: float | None = ROBUST,
           criterion: str = "mdr", force: bool = False) -> dict:
    """The ``k`` most diverse grasps among those scoring >= ``min_robustness`` on ``criterion``
    (farthest-point sampling on :func:`selection_features`, starting from the most robust), written
    as a run directory ``out`` (relative paths are inside ``run_dir``) that replay, plot and export
    read. ``min_robustness`` None (or 0 without a robustness file): every success is a candidate."""
    from e2r.runs.repertoire import load_repertoire, save_arrays, subset_arrays

    src = Path(run_dir)
    if k < 1:
        raise E2RError(f"--k must be >= 1, got {k}")
    if criterion not in CRITERIA:
        raise E2RError(f"unknown criterion {criterion!r}; choose from {', '.join(CRITERIA)}")
    if min_robustness is not None and not 0.0 <= min_robustness <= 1.0:
        raise E2RError(f"--min-robustness is a success fraction between 0 and 1, got {min_robustness}")
    rep = load_repertoire(src)
    n = len(rep)
    if n == 0:
        raise E2RError(f"the repertoire in {src} holds no success: nothing to select")
    scores = None
    if rep.robustness is not None and f"{criterion}_score" in rep.robustness.arrays:
        scores = rep.robustness.score(criterion, n)
    if min_robustness is not None and min_robustness > 0:
        if scores is None:
            raise E2RError(f"{src} has no {criterion!r} robustness scores: run e2r robustness {src} --criteria "
                           f"{criterion} first (or pass --min-robustness 0 to select on diversity alone)")
        candidates = np.flatnonzero(np.nan_to_num(scores, nan=-1.0) >= min_robustness)
    else:
        candidates = np.arange(n)
    if len(candidates) == 0:
        best = np.nanmax(scores) if scores is not None and np.isfinite(scores).any() else float("nan")
        fix = "lower --min-robustness"
        physics = rep.robustness.meta.get("physics") or {}  # no candidate: there are scores, so a file
        if criterion in ARM_NOISE and physics.get("backend") == "mujoco":
            fix += (f", or score on PyBullet (e2r robustness {src} --sim pybullet --force): on MuJoCo grasps rarely "
                    "survive the arm noise (docs/robustness.md)")
        raise E2RError(f"no grasp of {src} scores >= {min_robustness} on {criterion} (best: {best:.2f}); {fix}")
    x = selection_features(rep)[candidates]
    if scores is not None:
        cs = np.nan_to_num(scores[candidates], nan=-1.0)
        first = int(np.flatnonzero(cs == cs.max())[0])
    else:
        first = 0
    picked = candidates[farthest_point_sampling(x, k, first)]
    dest = Path(out)
    if not dest.is_absolute():
        dest = src / dest
    if dest.resolve() == src.resolve():
        raise E2RError(f"--out {out} is the run {src} itself: its repertoire would be replaced by the selection; "
                       "pick another --out (a relative one goes inside the run)")
    if dest.exists() and not dest.is_dir():
        raise E2RError(f"--out {dest} exists and is not a directory; pick another --out")
    if dest.is_dir() and any(dest.iterdir()):
        if (dest / "selection.json").exists():
            if not force:
                raise E2RError(f"{dest} already holds a selection; pass --force to replace it, or pick another --out")
            for name in SELECTION_FILES:  # replaced as a whole: no score file of the old selection stays
                (dest / name).unlink(missing_ok=True)
        elif not force:
            raise E2RError(f"{dest} is a non-empty folder that is not an e2r selection; pick another --out, or pass "
                           "--force to write the selection into it (other files are kept)")
    dest.mkdir(parents=True, exist_ok=True)
    save_arrays(dest, subset_arrays(rep.arrays, picked), {**rep.meta, "selected_from": str(src.resolve()),
                                                           "source_rows": draw_keys(rep)[picked].tolist()})
    for name in ("config.json", "summary.json"):
        if (src / name).exists():
            doc = json.loads((src / name).read_text())
            if name == "summary.json":
                doc.update(successes=len(picked), selected_from=str(src.resolve()))
            write_json(dest / name, doc)
    if rep.robustness is not None:  # the selected grasps' scores, same format
        rb = rep.robustness
        pos = {int(g): i for i, g in enumerate(rb.grasp_index)}
        have = [j for j, g in enumerate(picked) if int(g) in pos]
        rows = np.asarray([pos[int(picked[j])] for j in have], np.int64)
        m = len(rb.grasp_index)
        arrays = {key: v[rows] for key, v in rb.arrays.items() if key != "grasp_index" and len(v) == m}
        arrays["grasp_index"] = np.asarray(have, np.int64)  # rows of the selection's repertoire
        npz = dest / "robustness.npz"
        tmp = npz.with_name(npz.name + ".tmp")
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        tmp.replace(npz)
        write_json(dest / "robustness.json", {**rb.meta, "repertoire_n": len(picked), "sample": None,
                                               "selected_from": str(src.resolve())})
    sel = {"source": str(src.resolve()), "k": int(k), "selected": len(picked), "candidates": int(len(candidates)),
           "criterion": criterion, "min_robustness": min_robustness, "indices": picked.tolist(),
           "scores": None if scores is None else [None if not np.isfinite(v) else float(v) for v in scores[picked]],
           "features": "b2/0.1 m, b3, b4/0.1 m, b5, contact_point/0.05 m; farthest-point sampling from the most robust"}
    write_json(dest / "selection.json", sel)
    return {"out": str(dest), **{key: sel[key] for key in ("selected", "candidates", "criterion", "min_robustness",
                                                          "indices")}}
