"""The run loop shared by the four algorithms: budget, logging, checkpoints, resume, outputs.

Run directory layout (``DIR``):

* ``config.json``     the resolved run configuration (``RunConfig``) and its hash;
* ``checkpoint.npz``  the algorithm's ``state_dict()`` after the last checkpointed generation
                      (written atomically; arrays + JSON, no pickle);
* ``metrics.jsonl``   one JSON line per generation (rollouts, successes, eligibility counts, offspring
                      per operator, E2R's cumulative regenerations and restarts, novelty statistics,
                      wall time);
* ``repertoire.npz`` + ``repertoire.json``  every successful rollout (see :mod:`e2r.runs.repertoire`);
* ``summary.json``    robot, object, algo, seed, budget, rollouts, successes, first_success_rollout,
                      wall_s and package versions;
* ``init_genomes.npy`` a copy of the genomes that seeded generation 0 (``RunConfig.init_genomes``);
* ``run.log``         the log.
"""

from __future__ import annotations

import dataclasses
import errno
import hashlib
import inspect
import json
import logging
import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from e2r.errors import E2RError
from e2r.runs.storage import CorruptFileError, atomic_path, load_tree, save_tree, write_json
from e2r.runs.rundir import check_same_system, recorded_task

log = logging.getLogger(__name__)

TASK_PARAMS: dict[str, Any] = {"half_way": 0.5}
"""Hyper-parameters of the rollout rather than of the algorithm, set like the algorithm's
(``--set half_way=0.25``, a TOML ``params`` entry) and recorded in ``config.json`` with them, with
their defaults: ``half_way`` is :attr:`e2r.assets.specs.SimConfig.half_way` (when b4, b5 are
recorded). Runs made before one existed hold its default (left out of the digest there)."""

RUN_FILES = ("config.json", "checkpoint.npz", "metrics.jsonl", "repertoire.npz", "repertoire.json", "summary.json",
             "init_genomes.npy", "run.log")


@dataclass
class RunConfig:
    """What a run does. ``params`` are the algorithm's hyper-parameters (constructor keywords)."""

    robot: str = "kuka_claw"
    object: str = "pb_mug"
    algo: str = "e2r"
    budget: int = 1000
    seed: int = 0
    checkpoint_every: int = 5
    """Generations between two checkpoints (a checkpoint is also written at the end and on SIGINT/SIGTERM)."""
    params: dict[str, Any] = field(default_factory=dict)
    sim: str = "pybullet"
    """Physics backend (``"pybullet"`` or ``"mujoco"``); a run cannot change it on resume."""
    init_genomes: str | None = None
    """Path of a (k, genome_dim) ``.npy`` of genomes in [-1, 1] (e.g. stored grasps) that seed
    generation 0: they are its first ``min(k, mu)`` rows, the rest are U(-1, 1) as usual (see
    :meth:`e2r.algorithms.base.Algorithm.set_initial_genomes`). Copied into the run directory."""

    def resolved(self) -> "RunConfig":
        """A copy whose ``params`` hold every hyper-parameter of the algorithm (defaults filled in).

        Checks names and types (a hyper-parameter takes the type of its default) and that the
        budget holds the initial population (``budget >= mu``); raises E2RError naming the field."""
        from e2r.algorithms import ALGORITHMS

        for name in ("robot", "object", "algo"):
            if not isinstance(getattr(self, name), str):
                raise E2RError(f"{name} must be a name (a string), got {_shown(getattr(self, name))}")
        for name in ("budget", "seed", "checkpoint_every"):
            if not _is_int(getattr(self, name)):
                raise E2RError(f"{name} must be an integer, got {_shown(getattr(self, name))}")
        if not isinstance(self.params, dict):
            raise E2RError(f"params must be a table of hyper-parameters, got {_shown(self.params)}")
        if self.init_genomes is not None and not isinstance(self.init_genomes, (str, os.PathLike)):
            raise E2RError(f"init_genomes must be the path of a .npy file, got {_shown(self.init_genomes)}")
        if self.algo not in ALGORITHMS:
            raise E2RError(f"unknown algorithm {self.algo!r}; choose one of {', '.join(sorted(ALGORITHMS))}")
        known: dict[str, Any] = {}
        for cls in reversed(ALGORITHMS[self.algo].__mro__):  # base classes first, subclasses override
            if "__init__" in cls.__dict__:
                for n, p in inspect.signature(cls.__dict__["__init__"]).parameters.items():
                    if p.default is not p.empty and n not in ("seed", "n_arm"):
                        known[n] = p.default
        known.update(TASK_PARAMS)
        unknown = sorted(set(self.params) - set(known))
        if unknown:
            raise E2RError(f"unknown hyper-parameter(s) {unknown} for {self.algo}; valid: {', '.join(sorted(known))}")
        for n, v in self.params.items():
            _check_param(n, v, known[n])
        if self.seed < 0:
            raise E2RError(f"seed must be a non-negative integer, got {self.seed}; e.g. --seed 0")
        if self.checkpoint_every < 1:
            raise E2RError(f"checkpoint_every must be >= 1 generation, got {self.checkpoint_every}")
        params = {**known, **self.params}
        mu = int(params.get("mu", 1))
        if self.budget < mu:
            raise E2RError(f"budget {self.budget} is smaller than the initial population: a run needs at least "
                           f"mu = {mu} rollouts; raise --budget to {mu} or more, or lower mu (--mu N, --set mu=N)")
        return dataclasses.replace(self, params=params)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def digest(self) -> str:
        """Hash of everything that changes results (the budget and checkpoint period excluded, so a
        finished run can be extended)."""
        d = self.to_dict()
        d.pop("budget")
        d.pop("checkpoint_every")
        if d["init_genomes"] is None:  # runs without seeds keep the digest they had before the field existed
            d.pop("init_genomes")
        if d["sim"] == "pybullet":  # PyBullet runs keep the digest they had before the field existed
            d.pop("sim")
        later = dict(TASK_PARAMS)
        try:
            from e2r.algorithms import ALGORITHMS

            later.update(ALGORITHMS[self.algo].LATER_PARAMS)
        except KeyError:
            pass
        for n, v in later.items():  # parameters added later, at their default: the digest they had before
            if n in d["params"] and json.dumps(d["params"][n]) == json.dumps(v):
                d["params"].pop(n)
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _shown(v: Any) -> str:
    """``v`` for an error message, with its type ("'100' (a string)")."""
    kind = {str: "a string", bool: "a boolean", int: "an integer", float: "a number", list: "a list",
            dict: "a table", type(None): "nothing"}.get(type(v), type(v).__name__)
    return f"{v!r} ({kind})"


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def _check_param(name: str, value: Any, default: Any) -> None:
    """A hyper-parameter must have its default's type (an integer is accepted for a float)."""
    if isinstance(default, bool):
        ok, want = isinstance(value, (bool, np.bool_)), "true or false"
    elif isinstance(default, int):
        ok, want = _is_int(value), "an integer"
    elif isinstance(default, float):
        ok, want = _is_int(value) or isinstance(value, (float, np.floating)), "a number"
    elif isinstance(default, str):
        ok, want = isinstance(value, str), "a string"
    else:
        return
    if not ok:
        example = f"{name}={json.dumps(default)}"
        raise E2RError(f"hyper-parameter {name} must be {want}, got {_shown(value)}; e.g. --set {example}")


def task_sim_config(cfg: RunConfig):
    """The physics settings of ``cfg``'s task: the defaults, with its :data:`TASK_PARAMS`."""
    from e2r.assets.specs import SimConfig

    return SimConfig(**{n: cfg.params.get(n, v) for n, v in TASK_PARAMS.items()})


def make_algorithm(cfg: RunConfig, genome_dim: int):
    from e2r.algorithms import ALGORITHMS

    cls = ALGORITHMS[cfg.algo]
    params = {n: v for n, v in cfg.params.items() if n not in TASK_PARAMS}
    try:
        return cls(genome_dim, seed=cfg.seed, **params)
    except (TypeError, ValueError) as exc:
        raise E2RError(f"bad hyper-parameters for {cfg.algo}: {exc}") from None


INIT_GENOMES_FILE = "init_genomes.npy"


def load_init_genomes(path: str | os.PathLike, genome_dim: int) -> np.ndarray:
    """The (k, genome_dim) float64 genomes of a ``.npy`` file; :class:`E2RError` naming the problem otherwise."""
    p = Path(path)
    try:
        g = np.load(p, allow_pickle=False)
    except FileNotFoundError:
        raise E2RError(f"initial genomes file not found: {p}") from None
    except (ValueError, OSError, EOFError):
        from e2r.runs.storage import npy_problem

        raise E2RError(f"initial genomes {p} cannot be read: it is {npy_problem(p)}; save a (k, {genome_dim}) float "
                       "array with numpy.save") from None
    if not isinstance(g, np.ndarray) or g.dtype == bool or not (np.issubdtype(g.dtype, np.integer)
                                                                or np.issubdtype(g.dtype, np.floating)):
        kind = getattr(g, "dtype", type(g).__name__)
        raise E2RError(f"initial genomes {p} holds {kind} values, not numbers; save a (k, {genome_dim}) float array "
                       "with numpy.save")
    if g.ndim == 1 and g.shape[0] == genome_dim:
        g = g[None]
    if g.ndim != 2 or g.shape[1] != genome_dim or len(g) == 0:
        raise E2RError(f"initial genomes {p} must have shape (k, {genome_dim}) for this robot, got {g.shape}")
    g = np.asarray(g, np.float64)
    if not np.isfinite(g).all() or np.abs(g).max() > 1.0 + 1e-9:
        raise E2RError(f"initial genomes {p} must be finite and within [-1, 1] (genes are normalised)")
    return g


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for pkg in ("e2r", "numpy", "scipy", "pybullet", "mujoco"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:  # pragma: no cover
            out[pkg] = "unknown"
    return out


class _Signals:
    """Turns SIGINT/SIGTERM into a flag checked between generations; a second one stops at once
    with ``KeyboardInterrupt(second)`` (a sentence for the user)."""

    def __init__(self, second: str = "interrupted twice: stopped at once") -> None:
        self.caught: int | None = None
        self.second = second
        self._old: dict = {}

    def __enter__(self) -> "_Signals":
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread
                pass
        return self

    def _handle(self, signum, frame) -> None:
        if self.caught is not None:  # second signal: stop now
            raise KeyboardInterrupt(self.second)
        self.caught = signum
        log.warning("signal %d: finishing this generation, checkpointing and stopping (again to stop at once)", signum)

    def __exit__(self, *exc) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _generation_metrics(algo, outcomes, info: dict, first_success: int | None, wall: float) -> dict:
    from e2r.algorithms.base import OPERATORS

    elig = outcomes.eligible_under(getattr(algo, "eligibility", "qd_grasp"))  # Random has no convention
    nov_stats = {}
    for name, v in (info.get("novelty") or {}).items():
        v = np.asarray(v, float)
        v = v[np.isfinite(v)]
        if len(v):
            nov_stats[name] = {"mean": float(v.mean()), "max": float(v.max())}
    return {
        "generation": int(algo.generation),
        "rollouts": int(algo.n_evaluated),
        "batch": int(len(outcomes)),
        "successes": int(len(algo.successes)),
        "batch_successes": int(np.sum(outcomes.success)),
        "first_success_rollout": first_success,
        "eligible": {name: int(m.sum()) for name, m in elig.items()},
        "operators": {name: int(c) for name, c in zip(OPERATORS, np.bincount(np.asarray(info["operator"], np.int64),
                                                                             minlength=len(OPERATORS)))},
        "regenerations": int(getattr(algo, "n_regenerations", 0)),  # E2R's cumulative counters
        "restarts": int(getattr(algo, "n_restarts", 0)),
        "valid": int(np.sum(outcomes.valid)),
        "touched": int(np.sum(outcomes.touched)),
        "novelty": nov_stats,
        "wall_s": round(wall, 3),
    }


def coverage_tracker(task):
    """A :class:`e2r.metrics.CoverageTracker` on the task's operational space and object surface
    (the GC fraction is left out, with a warning, when the object's mesh cannot be read)."""
    from e2r.assets.packs import object_surface_points
    from e2r.metrics import CoverageTracker

    lo, hi = task.robot.scene.op_space()
    try:
        surface = object_surface_points(task.object)
    except E2RError as exc:
        log.warning("no grasp-coverage fraction: %s", exc)
        surface = None
    return CoverageTracker(lo, hi, surface_points=surface)


OWN_FILES = (*RUN_FILES, "stderr.log", "failed.json")
"""Files e2r writes into a run directory (``stderr.log``, ``failed.json``: by ``e2r compare``)."""


def foreign_files(folder: Path) -> list[str]:
    """Names in ``folder`` that are not e2r's own run files (:data:`OWN_FILES`, ``*.tmp``), sorted."""
    return sorted(p.name for p in folder.iterdir() if p.name not in OWN_FILES and not p.name.endswith(".tmp"))


def shown_names(names: list[str]) -> str:
    """The first three of ``names`` for a message, then ``...``."""
    return ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")


def check_dir(out: Path, resume: bool, force: bool) -> None:
    """Refuse to clobber, touching nothing: a DIR holding a run (any run file but the logs) needs
    ``resume`` or ``force``; a non-empty DIR that is not a run needs ``force``."""
    if out.exists() and not out.is_dir():
        raise E2RError(f"--out {out} exists and is not a directory; choose another --out")
    holds_run = out.is_dir() and any((out / name).exists() for name in RUN_FILES if name != "run.log")
    if resume:
        if not holds_run:
            raise E2RError(f"nothing to resume in {out} (no run there)")
        return
    if holds_run and not force:
        raise E2RError(f"{out} already holds a run; use --resume {out} to continue it or --force to overwrite it")
    if out.is_dir() and not force:
        try:
            foreign = foreign_files(out)
        except OSError as exc:
            raise E2RError(f"cannot read --out {out} ({exc.strerror}); choose another --out") from None
        if foreign:
            raise E2RError(f"--out {out} is a non-empty folder that is not an e2r run (it holds "
                           f"{shown_names(foreign)}); choose a new or empty folder, or add --force to write the run "
                           "into it (other files are kept)")


def prepare_dir(out: Path, resume: bool, force: bool) -> None:
    """:func:`check_dir`, then create ``out`` (``force`` deletes e2r's own run files only).
    An OS error (read-only, no permission, cannot be created) is an E2RError naming ``out``."""
    check_dir(out, resume, force)
    existed = out.exists()
    try:
        if force and not resume and out.is_dir():
            for name in RUN_FILES:
                if name != "run.log":
                    (out / name).unlink(missing_ok=True)
            for p in out.glob("*.tmp"):
                p.unlink()
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".e2r-write-test.tmp"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        if not existed:
            try:
                out.rmdir()
            except OSError:
                pass
        raise E2RError(f"cannot write the run directory {out} ({exc.strerror or exc}); choose another --out") from None


CAMPAIGN_ENV = "E2R_CAMPAIGN"
"""Set by ``e2r compare`` for the ``e2r run`` processes of its cells (the campaign directory): their
advice then names what the campaign offers (``e2r compare`` has no ``--resume``)."""


def start_over(out: Path, name: str) -> str:
    """How to start run ``out`` over when its ``name`` is damaged: ``e2r run --force``, or in a
    campaign (:data:`CAMPAIGN_ENV`) the same ``e2r compare`` command, which starts a cell without
    a checkpoint or config.json over."""
    if os.environ.get(CAMPAIGN_ENV):
        return (f"move {out / name} away and run the same e2r compare command again: it starts this run over "
                "(the campaign's other runs are kept)")
    return "move it away and use --force to start over" if name == "checkpoint.npz" else "start a new run with --force"


def load_run_config(out: Path) -> RunConfig:
    if not out.exists():
        raise E2RError(f"nothing to resume: there is no folder {out}; check the path (e2r run --resume DIR takes the "
                       "run's own --out)")
    if not out.is_dir():
        raise E2RError(f"nothing to resume: {out} is a file, not a run directory")
    try:
        doc = json.loads((out / "config.json").read_text())
        return RunConfig(**doc["run"])
    except FileNotFoundError:
        raise E2RError(f"{out}/config.json is missing: {out} is not an e2r run directory") from None
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise E2RError(f"{out}/config.json is corrupt ({exc}); {start_over(out, 'config.json')}") from None


def run(cfg: RunConfig, out_dir: str | os.PathLike, *, resume: bool = False, force: bool = False,
        progress: bool = True, evaluate=None, stop_after: int | None = None, executor: str | None = None,
        workers: int = 1, scheduler: str | None = None, chunk_size: int | None = None, log_file: bool = False,
        dashboard: str | None = None) -> dict:
    """Run ``cfg`` into ``out_dir`` and return the summary.

    Rollouts run on ``executor`` ("serial", "process" or "dask"; default "process" when
    ``workers`` > 1, "dask" with a ``scheduler`` address, else "serial"; see
    :mod:`e2r.runs.executors`): the results do not depend on it. ``evaluate`` (genomes -> Outcomes)
    replaces the executor (tests); ``stop_after`` stops (with a checkpoint) after that many
    generations of this call, as a signal would. ``log_file``: log to ``out_dir/run.log`` (one
    line per generation and a closing line). ``dashboard``: address of the Dask dashboard
    (self-started cluster only; default none).

    The configuration, the task and the checkpoint are checked before anything is written: a
    refused run leaves ``out_dir`` as it was.
    """
    from e2r.physics.task import make_task

    from e2r.runs.executors import check_executor_args, make_executor

    out = Path(out_dir)
    check_dir(out, resume, force)
    check_executor_args(executor, workers, chunk_size)
    cfg = cfg.resolved()
    task = make_task(cfg.robot, cfg.object, sim=task_sim_config(cfg), backend=cfg.sim)
    described = None  # task.describe(), computed once: it hashes every model file
    if resume:
        described = task.describe()
        check_same_system(out, recorded_task(out), described, "start a new run in another DIR")
    algo = make_algorithm(cfg, task.genome_dim)
    first_success: int | None = None
    wall_before = 0.0
    ckpt = out / "checkpoint.npz"
    resumed = resume and ckpt.exists()
    if resumed:
        try:
            state, meta = load_tree(ckpt)
        except CorruptFileError as exc:
            raise E2RError(f"{exc}; the checkpoint was left untouched: {start_over(out, 'checkpoint.npz')}") from None
        if meta.get("config_digest") != cfg.digest():
            raise E2RError(f"{ckpt} belongs to another configuration (digest {meta.get('config_digest')} != "
                           f"{cfg.digest()}); resume with the run's own config or start a new run in another DIR")
        try:
            algo.load_state_dict(state)
        except (KeyError, ValueError, TypeError) as exc:
            raise E2RError(f"{ckpt} does not match this algorithm ({exc}); the checkpoint was left untouched") from None
        first_success = meta.get("first_success_rollout")
        wall_before = float(meta.get("wall_s", 0.0))
    seeds = None
    if cfg.init_genomes is not None:  # read and checked before anything is written
        copy = out / INIT_GENOMES_FILE
        seeds = load_init_genomes(copy if resume and copy.exists() else cfg.init_genomes, task.genome_dim)
    pool = None
    if evaluate is None:  # started before anything is written: an executor that cannot start leaves nothing
        kw = {} if dashboard is None else {"dashboard": dashboard}
        pool = make_executor(task, executor, workers, scheduler, chunk_size, **kw)
    try:
        prepare_dir(out, resume, force)
    except BaseException:
        if pool is not None:
            pool.close()
        raise
    handler = _file_log(out) if log_file else None
    try:
        with _io_errors(out, algo if resumed else None):
            if resumed:
                _truncate_metrics(out / "metrics.jsonl", algo.n_evaluated)
                log.info("resumed %s at generation %d (%d rollouts)", out, algo.generation, algo.n_evaluated)
            elif resume:
                _truncate_metrics(out / "metrics.jsonl", -1)
            init_doc = {}
            if seeds is not None:
                copy = out / INIT_GENOMES_FILE
                if not copy.exists():
                    with atomic_path(copy) as tmp, open(tmp, "wb") as fh:
                        np.save(fh, seeds)
                if algo.n_evaluated == 0 and algo.pending_genomes is None:  # generation 0 not asked yet
                    algo.set_initial_genomes(seeds)
                init_doc = {"init_genomes": {"file": INIT_GENOMES_FILE, "rows": len(seeds),
                                             "used": min(len(seeds), algo.mu),
                                             "sha256": hashlib.sha256(seeds.tobytes()).hexdigest()}}
            if described is None:
                described = task.describe()
            write_json(out / "config.json", {"run": cfg.to_dict(), "digest": cfg.digest(), "task": described,
                                             **init_doc})
        on_rollout = None
        if pool is not None:
            evaluate = pool.evaluate
            on_rollout = True
            log.info("executor %s with %d worker(s)", pool.name, pool.workers)
        summary = _loop(cfg, out, task, algo, evaluate, ckpt, first_success, wall_before, progress, stop_after, pool,
                        streams=on_rollout is not None, resumed=resumed, described=described)
        fs = summary["first_success_rollout"]
        log.info("finished: %d rollouts, successes %d, %s, %.1f s", summary["rollouts"], summary["successes"],
                 "no success" if fs is None else f"first success at rollout {fs} (0-based)", summary["wall_s"])
        return summary
    except KeyboardInterrupt as exc:
        _closing(handler, logging.WARNING, f"stopped: {str(exc) or 'interrupted'}")
        raise
    except E2RError as exc:
        _closing(handler, logging.ERROR, f"failed: {exc}")
        raise
    except Exception as exc:
        _closing(handler, logging.ERROR, f"failed: {type(exc).__name__}: {exc}")
        raise
    finally:
        if pool is not None:
            pool.close()
        if handler is not None:
            logging.getLogger().removeHandler(handler)
            handler.close()


def _closing(handler: logging.Handler | None, level: int, msg: str) -> None:
    """The closing line of run.log for a failed or stopped run (run.log only: the console gets the error once)."""
    if handler is not None:
        handler.handle(log.makeRecord(log.name, level, __file__, 0, msg, (), None))


class _RunLogFilter(logging.Filter):
    """run.log keeps e2r's INFO and everybody else's WARNING and above (no Dask chatter)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= (logging.INFO if record.name.startswith("e2r") else logging.WARNING)


def _file_log(out: Path) -> logging.Handler:
    handler = logging.FileHandler(out / "run.log")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    handler.addFilter(_RunLogFilter())
    logging.getLogger().addHandler(handler)
    e2r_log = logging.getLogger("e2r")
    if e2r_log.getEffectiveLevel() > logging.INFO:
        e2r_log.setLevel(logging.INFO)
    return handler


class _io_errors:
    """Turn an OSError while writing ``out`` into one E2RError line that says what is safe: the
    last checkpoint on disk (``last``: (generation, rollouts) or None) stays intact."""

    def __init__(self, out: Path, algo=None) -> None:
        self.out = out
        self.last: tuple[int, int] | None = None if algo is None else (algo.generation, algo.n_evaluated)

    def __enter__(self) -> "_io_errors":
        return self

    def __exit__(self, kind, exc, tb) -> bool:
        if exc is None or not isinstance(exc, OSError):
            return False
        where = exc.filename or self.out
        reason = {errno.ENOSPC: "the disk is full", errno.EDQUOT: "the disk quota is exceeded",
                  errno.EROFS: "the file system is read-only"}.get(exc.errno, exc.strerror or str(exc))
        if self.last is None:
            kept = "no checkpoint had been written yet; free space and start again"
        else:
            kept = (f"the previous checkpoint {self.out / 'checkpoint.npz'} (generation {self.last[0]}, {self.last[1]} "
                    f"rollouts) is intact: free space and resume with e2r run --resume {self.out}")
        raise E2RError(f"cannot write {where}: {reason}; {kept}") from None


def _loop(cfg: RunConfig, out: Path, task, algo, evaluate, ckpt: Path, first_success, wall_before: float,
          progress: bool, stop_after: int | None, pool, streams: bool = False, resumed: bool = False,
          described: dict | None = None) -> dict:
    """The generation loop of :func:`run`: ask, evaluate, tell, log, checkpoint; then the outputs."""
    from e2r.runs.repertoire import save_repertoire

    coverage = coverage_tracker(task)
    if len(algo.successes):
        flat, offsets = algo.successes.paths()
        coverage.add(flat, algo.successes.descriptor_outcomes.contact_point, offsets=offsets)
    io = _io_errors(out, algo if resumed else None)

    def checkpoint(wall: float) -> None:
        save_tree(ckpt, algo.state_dict(), meta={"config_digest": cfg.digest(), "first_success_rollout": first_success,
                                                 "wall_s": wall, "generation": algo.generation,
                                                 "rollouts": algo.n_evaluated})
        io.last = (algo.generation, algo.n_evaluated)

    bar = _progress(cfg.budget, algo.n_evaluated, len(algo.successes)) if progress else None
    kw = {}
    if streams and bar is not None:
        kw["on_rollout"] = lambda _i: bar.update(1)
    t_start = time.perf_counter()
    gens_here = 0
    stopped = None
    second = (f"interrupted twice: stopped at once, this generation is lost; resume from the last checkpoint with "
              f"e2r run --resume {out}")
    with io, _Signals(second) as sig, open(out / "metrics.jsonl", "a") as metrics:
        while algo.n_evaluated + algo.next_batch_size <= cfg.budget:
            pending = algo.pending_genomes  # asked before a checkpoint, not yet told: evaluated first
            genomes = algo.ask() if pending is None else pending
            t_gen = time.perf_counter()
            outcomes = evaluate(genomes, **kw)
            t_eval = time.perf_counter() - t_gen
            if len(outcomes) != len(genomes):  # never a finished run that simulated less than it counts
                checkpoint(wall_before + time.perf_counter() - t_start)  # the generations before this one
                gen = algo.generation + 1 if algo.n_evaluated else 0
                raise E2RError(f"the executor returned {len(outcomes)} outcome(s) for the {len(genomes)} genomes of "
                               f"generation {gen}: nothing of that generation was kept; the run is checkpointed at "
                               f"{algo.n_evaluated} rollouts: resume it with e2r run --resume {out}")
            info = algo.tell(genomes, outcomes)
            if first_success is None and len(algo.successes):
                first_success = int(algo.successes.rollout_index.min())
            wall = wall_before + time.perf_counter() - t_start
            won = np.asarray(outcomes.valid, bool) & np.asarray(outcomes.success, bool)  # as the success archive
            if won.any():
                coverage.add(outcomes.ee_path[won], outcomes.contact_point[won])
            record = _generation_metrics(algo, outcomes, info, first_success, wall)
            record.update(approach_coverage=coverage.ac, grasp_coverage=coverage.gc,
                          grasp_coverage_fraction=coverage.gc_fraction)
            metrics.write(json.dumps(record) + "\n")
            metrics.flush()
            log.info("generation %d: %d rollouts, successes %d (%s), AC %.4f, GC %d, %.1f rollouts/s",
                     record["generation"], record["rollouts"], record["successes"],
                     "none yet" if first_success is None else f"first at rollout {first_success}",
                     record["approach_coverage"], record["grasp_coverage"], len(genomes) / max(t_eval, 1e-9))
            gens_here += 1
            if bar is not None:
                if not kw:
                    bar.update(len(genomes))
                bar.set_postfix(successes=len(algo.successes), gen=algo.generation,
                                refresh=getattr(bar, "e2r_tty", True))
            if sig.caught is not None or (stop_after is not None and gens_here >= stop_after):
                stopped = "signal" if sig.caught is not None else "stop_after"
                break
            if algo.generation % cfg.checkpoint_every == 0:
                checkpoint(wall)
    wall = wall_before + time.perf_counter() - t_start
    if bar is not None:
        bar.close()
    if described is None:
        described = task.describe()
    with io:
        checkpoint(wall)
        save_repertoire(out, algo.successes, meta={"robot": cfg.robot, "object": cfg.object, "algo": cfg.algo,
                                                   "seed": cfg.seed, "genome_dim": task.genome_dim,
                                                   "episode_steps": task.episode_steps})
        summary = {
            "robot": cfg.robot,
            "object": cfg.object,
            "algo": cfg.algo,
            "seed": cfg.seed,
            "budget": cfg.budget,
            "rollouts": int(algo.n_evaluated),
            "generations": int(algo.generation),
            "successes": int(len(algo.successes)),
            "first_success_rollout": first_success,
            "wall_s": round(wall, 3),
            "finished": stopped is None,
            "executor": None if pool is None else {"name": pool.name, "workers": pool.workers, **pool.stats},
            "assets_digest": described["assets_digest"],
            "backend": task.backend,
            "backend_version": described["backend_version"],
            "physics_revision": described["physics_revision"],
            "success_rule": described["success_rule"],
            "versions": _versions(),
        }
        write_json(out / "summary.json", summary)
    if stopped == "signal":
        raise KeyboardInterrupt(f"stopped by signal after a checkpoint at generation {algo.generation} "
                                f"({algo.n_evaluated} rollouts); resume with: e2r run --resume {out}")
    return summary


def _truncate_metrics(path: Path, rollouts: int) -> None:
    """Drop metric lines written after the checkpoint taken at ``rollouts`` (they will be written again)."""
    if not path.exists():
        return
    keep = []
    for line in path.read_text().splitlines():
        try:
            if json.loads(line)["rollouts"] <= rollouts:
                keep.append(line)
        except (json.JSONDecodeError, KeyError, TypeError):
            break  # a torn last line from a kill
    with atomic_path(path) as tmp:
        tmp.write_text("".join(line + "\n" for line in keep))


NON_TTY_INTERVAL = 30.0
"""Seconds between two progress updates written to a stderr that is not a terminal (a log file, a
pipe, a batch job's output): at most one line per half minute instead of one per update (tqdm's
``\r`` updates pile up there: a 4,000-rollout run wrote 200 kB of them)."""


def progress_bar(total: int, initial: int = 0, unit: str = "rollout", **kw):
    """A tqdm bar on stderr, throttled to one update per :data:`NON_TTY_INTERVAL` when stderr is not a
    terminal. ``bar.e2r_tty``: whether it is (pass ``refresh=bar.e2r_tty`` to ``set_postfix``, which
    would otherwise write a line per call)."""
    import sys

    from tqdm import tqdm

    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):  # closed or replaced by an object without isatty
        tty = False
    extra = {} if tty else {"mininterval": NON_TTY_INTERVAL, "maxinterval": NON_TTY_INTERVAL}
    bar = tqdm(total=total, initial=initial, unit=unit, dynamic_ncols=True, **extra, **kw)
    bar.e2r_tty = tty
    return bar


def _progress(total: int, done: int, successes: int):
    bar = progress_bar(total, done, "rollout", smoothing=0.1)
    bar.set_postfix(successes=successes, refresh=bar.e2r_tty)
    return bar
