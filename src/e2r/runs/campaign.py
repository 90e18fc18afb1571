"""Campaigns: every robot x object x algorithm x seed combination, resumable, then a report.

Layout of a campaign directory ``DIR``::

    DIR/campaign.json                      the grid and the shared settings (budget, params)
    DIR/runs/<robot>/<object>/<algo>/s<seed>/   one ``e2r run`` directory per combination
    DIR/report.md, report.json, runs.csv, fig*.png   written by :func:`e2r.analysis.report.write_report`

Each run is a separate ``e2r run`` process (``--out`` its directory), so a crash or a kill loses
at most that run's last few generations: a finished run (its ``summary.json`` says finished with
at least the campaign's budget) is kept, an unfinished one is resumed from its checkpoint, and a
run directory without a checkpoint is started over. ``jobs`` runs go at once.
"""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

from e2r.errors import E2RError
from e2r.runs.rundir import check_same_system, recorded_task
from e2r.runs.run import CAMPAIGN_ENV
from e2r.runs.storage import write_json

log = logging.getLogger(__name__)

FORMAT = "e2r.campaign/1"


@dataclass
class Campaign:
    """The grid of a campaign and the settings shared by its runs."""

    robots: list[str]
    objects: list[str]
    algos: list[str]
    seeds: list[int]
    budget: int
    params: dict = field(default_factory=dict)
    """Hyper-parameter overrides given to every run (``--set NAME=VALUE``)."""
    run_args: list[str] = field(default_factory=list)
    """Extra ``e2r run`` arguments given to every run (e.g. ``["--executor", "process"]``)."""

    def __post_init__(self) -> None:
        from e2r.algorithms import ALGORITHMS

        for kind, values in (("robots", self.robots), ("objects", self.objects), ("algos", self.algos),
                             ("seeds", self.seeds)):
            if not values:
                raise E2RError(f"a campaign needs at least one of {kind}")
        bad = [a for a in self.algos if a not in ALGORITHMS]
        if bad:
            raise E2RError(f"unknown algorithm(s) {bad}; choose from {', '.join(ALGORITHMS)}")
        if self.budget < 1:
            raise E2RError("--budget must be >= 1")

    @property
    def sim(self) -> str:
        """The physics backend of the campaign's runs (``--sim`` in ``run_args``, else PyBullet)."""
        args = self.run_args
        for i, a in enumerate(args):
            if a == "--sim" and i + 1 < len(args):
                return args[i + 1]
            if a.startswith("--sim="):
                return a.split("=", 1)[1]
        return "pybullet"

    def cells(self) -> list[tuple[str, str, str, int]]:
        """(robot, object, algo, seed) combinations, in a fixed order (seeds innermost)."""
        return [(r, o, a, s) for r in self.robots for o in self.objects for a in self.algos for s in self.seeds]

    def to_dict(self) -> dict:
        return {"format": FORMAT, **asdict(self)}


def validate(c: Campaign) -> None:
    """Check every cell's run configuration (names, model files, hyper-parameters, budget) before
    any run starts; raises one E2RError listing each distinct problem with the cells it hits."""
    from e2r.runs.run import RunConfig, make_algorithm
    from e2r.physics.task import make_task

    problems: dict[str, list[str]] = {}
    dims: dict[tuple[str, str], int | E2RError] = {}
    for robot, obj, algo, seed in c.cells():
        name = f"{robot}/{obj}/{algo}/s{seed}"
        try:
            if (robot, obj) not in dims:
                try:
                    dims[robot, obj] = make_task(robot, obj).genome_dim
                except E2RError as exc:
                    dims[robot, obj] = exc
            dim = dims[robot, obj]
            if isinstance(dim, E2RError):
                raise dim
            cfg = RunConfig(robot=robot, object=obj, algo=algo, budget=c.budget, seed=seed, params=dict(c.params))
            make_algorithm(cfg.resolved(), dim)
        except E2RError as exc:
            problems.setdefault(str(exc), []).append(name)
    if problems:
        parts = []
        for msg, names in problems.items():
            where = names[0] if len(names) == 1 else f"{names[0]} and {len(names) - 1} more run(s)"
            parts.append(f"{where}: {msg}")
        raise E2RError(f"the campaign cannot run, nothing was started: {'; '.join(parts)}")


def run_dir(out: Path, robot: str, obj: str, algo: str, seed: int) -> Path:
    return Path(out) / "runs" / robot / obj / algo / f"s{seed}"


def run_state(d: Path, budget: int) -> str:
    """``"done"`` (finished with >= budget rollouts), ``"resume"`` (a checkpoint exists) or ``"new"``."""
    summary = d / "summary.json"
    if summary.exists():
        try:
            s = json.loads(summary.read_text())
            if s.get("finished") and int(s.get("budget", 0)) >= budget:
                return "done"
        except (json.JSONDecodeError, TypeError, ValueError):
            pass
    if (d / "checkpoint.npz").exists() and (d / "config.json").exists():
        return "resume"
    return "new"


def _check_system(d: Path, robot: str, obj: str, sim: str, described: dict[tuple[str, str], dict]) -> None:
    """Refuse a kept or resumed cell whose run (its config.json) simulated another system than
    ``robot`` + ``obj`` on ``sim`` now: the rule of ``e2r run --resume`` (e2r.runs.rundir), one line.
    ``described``: task descriptions already taken, by (robot, object)."""
    from e2r.physics.task import make_task

    if (robot, obj) not in described:
        described[(robot, obj)] = make_task(robot, obj, sim=sim).describe()
    check_same_system(d, recorded_task(d), described[(robot, obj)],
                      "use another --out (a campaign cannot mix two simulated systems)")


def run_command(c: Campaign, d: Path, robot: str, obj: str, algo: str, seed: int, state: str) -> list[str]:
    """The ``e2r run`` command line of one cell."""
    cmd = [sys.executable, "-m", "e2r.cli", "run", "--no-progress", "--budget", str(c.budget)]
    if state == "resume":
        return cmd + ["--resume", str(d)] + c.run_args
    cmd += ["--robot", robot, "--object", obj, "--algo", algo, "--seed", str(seed), "--out", str(d), "--force"]
    for k, v in c.params.items():
        cmd += ["--set", f"{k}={json.dumps(v)}"]
    return cmd + c.run_args


def load_campaign(out: Path) -> Campaign:
    p = Path(out) / "campaign.json"
    try:
        doc = json.loads(p.read_text())
        doc.pop("format", None)
        return Campaign(**doc)
    except FileNotFoundError:
        raise E2RError(f"{out} is not a campaign directory (no campaign.json); run e2r compare --out {out} first") from None
    except (json.JSONDecodeError, TypeError) as exc:
        raise E2RError(f"{p} is corrupt ({exc}); start the campaign in a new --out") from None


FAILED_FILE = "failed.json"
"""Written into a run directory whose last ``e2r run`` failed: ``{"exit": code, "reason": one line}``."""


def failure_reason(text: str, rc: int) -> str:
    """One line saying why a run failed: its last ``e2r:`` message, else its last line, else the exit code."""
    lines = [x.strip() for x in text.splitlines() if x.strip()]
    own = [x for x in lines if x.startswith("e2r:")]
    if own:
        return own[-1].removeprefix("e2r: error: ").removeprefix("e2r: ")
    if rc < 0:
        return f"killed by signal {-rc}" + (f" (last output: {lines[-1]})" if lines else "")
    return lines[-1] if lines else f"exit code {rc}, no message"


def read_failure(d: Path) -> dict | None:
    """The ``failed.json`` of run directory ``d`` (None when absent or unreadable)."""
    try:
        doc = json.loads((Path(d) / FAILED_FILE).read_text())
        return doc if isinstance(doc, dict) else None
    except (OSError, json.JSONDecodeError):
        return None


CAMPAIGN_FILES = ("campaign.json", "runs", "report.md", "report.json", "runs.csv", "figure_data.npz")
"""What e2r writes at the top of a campaign directory (and ``fig*.png``)."""


def check_campaign_dir(c: Campaign, out: Path, force: bool = False) -> None:
    """Refuse, touching nothing, the rules of ``e2r run --out``: ``out`` or a path where a cell's run
    goes that is a file; without ``force``, an ``out`` without ``campaign.json`` that holds other
    files than a campaign's, and a cell folder holding files that are not e2r's."""
    from e2r.runs.run import foreign_files, shown_names

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise E2RError(f"--out {out} exists and is not a directory; choose another --out")
    if out.is_dir() and not (out / "campaign.json").exists() and not force:
        names = sorted(p.name for p in out.iterdir() if p.name not in CAMPAIGN_FILES and not p.name.endswith(".tmp")
                       and not (p.name.startswith("fig") and p.name.endswith(".png")))
        if names:
            raise E2RError(f"--out {out} is a non-empty folder that is not an e2r campaign (it holds "
                           f"{shown_names(names)}); choose a new or empty folder, or add --force to write the "
                           "campaign into it (other files are kept)")
    for robot, obj, algo, seed in c.cells():
        d = run_dir(out, robot, obj, algo, seed)
        name = f"{robot}/{obj}/{algo}/s{seed}"
        p = out
        for part in d.relative_to(out).parts:
            p = p / part
            if p.exists() and not p.is_dir():
                raise E2RError(f"{p} is a file where the campaign puts the run {name}; move it away or choose "
                               "another --out")
        if d.is_dir() and not force:
            foreign = foreign_files(d)
            if foreign:
                raise E2RError(f"the run folder {d} holds files that are not e2r's ({shown_names(foreign)}); move "
                               "them away, or add --force to run into it (other files are kept)")


def run_campaign(c: Campaign, out: str | os.PathLike, jobs: int = 1, progress: bool = True,
                 force: bool = False) -> dict:
    """Run (or resume) every cell of ``c`` into ``out``, ``jobs`` at a time.

    Returns counts ``{"done", "ran", "failed"}`` and ``failures``: ``[{"run", "dir", "exit",
    "reason"}]``. A failed run gets a ``failed.json`` (its one-line reason, also in the report) and
    its ``stderr.log``; the next call tries it again. ``force``: write into a non-empty folder that
    is not a campaign, and run into cell folders holding other files (see :func:`check_campaign_dir`).
    A refused campaign (E2RError) leaves ``out`` as it was.
    """
    out = Path(out)
    check_campaign_dir(c, out, force)
    prev = out / "campaign.json"
    if prev.exists():
        old = load_campaign(out)
        if old.params != c.params:
            raise E2RError(f"{out} holds a campaign with other hyper-parameters ({old.params}); use another --out")
    todo = []
    done = 0
    described: dict[tuple[str, str], dict] = {}
    for robot, obj, algo, seed in c.cells():
        d = run_dir(out, robot, obj, algo, seed)
        state = run_state(d, c.budget)
        if state != "new":
            _check_system(d, robot, obj, c.sim, described)
        if state == "done":
            done += 1
        else:
            todo.append((robot, obj, algo, seed, d, state))
    out.mkdir(parents=True, exist_ok=True)
    write_json(prev, c.to_dict())
    log.info("campaign %s: %d runs finished, %d to run", out, done, len(todo))
    bar = None
    if progress:
        from e2r.runs.run import progress_bar

        bar = progress_bar(len(c.cells()), done, "run")
    failed = 0

    failures: list[dict] = []
    live: set = set()  # the running e2r run processes, to pass an interrupt on to
    lock = threading.Lock()
    stopping = threading.Event()

    def one(item) -> tuple[tuple, int, float, str]:
        robot, obj, algo, seed, d, state = item
        d.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        with open(d / "stderr.log", "ab") as err:
            start = err.tell()
            with lock:
                if stopping.is_set():
                    raise KeyboardInterrupt
                # in a process group of its own: a Ctrl-C reaches this process only, which passes it on
                # once (a run interrupted twice stops without its last generation)
                proc = subprocess.Popen(run_command(c, d, robot, obj, algo, seed, state), stdout=subprocess.DEVNULL,
                                        stderr=err, process_group=0, env={**os.environ, CAMPAIGN_ENV: str(out)})
                live.add(proc)
            try:
                rc = proc.wait()
            finally:
                with lock:
                    live.discard(proc)
        reason = ""
        if rc != 0:
            with open(d / "stderr.log", "rb") as fh:
                fh.seek(start)
                reason = failure_reason(fh.read().decode(errors="replace"), rc)
            write_json(d / FAILED_FILE, {"exit": rc, "reason": reason})
        else:
            (d / FAILED_FILE).unlink(missing_ok=True)
        return item, rc, time.perf_counter() - t0, reason

    def on_term(signum, frame):  # SIGTERM (a scheduler's stop) as Ctrl-C: the runs checkpoint
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        old_term = signal.signal(signal.SIGTERM, on_term)
    except ValueError:  # not the main thread: SIGTERM keeps its default
        old_term = None
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = [pool.submit(one, item) for item in todo]
        try:
            for fut in as_completed(futures):
                item, rc, wall, reason = fut.result()
                name = "/".join([item[0], item[1], item[2], f"s{item[3]}"])
                if rc != 0:
                    failed += 1
                    failures.append({"run": name, "dir": str(item[4]), "exit": rc, "reason": reason})
                    log.warning("run %s failed (exit %d, %.0f s): %s; see %s", name, rc, wall, reason,
                                item[4] / "stderr.log")
                else:
                    log.info("run %s finished in %.0f s", name, wall)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(failed=failed, refresh=bar.e2r_tty)
        except KeyboardInterrupt:
            # a SIGINT sent to this process alone (kill -INT, a scheduler) reaches no run: pass it on,
            # so that each run checkpoints and stops as on Ctrl-C; the pool then waits for them
            with lock:
                stopping.set()
                for proc in live:
                    proc.send_signal(signal.SIGINT)
            for fut in futures:
                fut.cancel()
            raise
        finally:
            if old_term is not None:
                signal.signal(signal.SIGTERM, old_term)
    if bar is not None:
        bar.close()
    return {"done": done, "ran": len(todo) - failed, "failed": failed, "failures": failures}
