"""Campaigns: every robot x object x algorithm x seed combination, resumable, then a report.

Layout of a campaign directory ``DIR``::

    DIR/campaign.json                      the grid and the shared settings (budget, params)
    DIR/runs/<robot>/<object>/<algo>/s<seed>/   one ``e2r run`` directory per combination
    DIR/report.md, report.json, runs.csv, fig*.png   written by :func:`e2r.report.write_report`

Each run is a separate ``e2r run`` process (``--out`` its directory), so a crash or a kill loses
at most that run's last few generations: a finished run (its ``summary.json`` says finished with
at least the campaign's budget) is kept, an unfinished one is resumed from its checkpoint, and a
run directory without a checkpoint is started over. ``jobs`` runs go at once.
"""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from pathlib import Path

from e2r.errors import E2RError
from e2r.storage import write_json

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

    def cells(self) -> list[tuple[str, str, str, int]]:
        """(robot, object, algo, seed) combinations, in a fixed order (seeds innermost)."""
        return [(r, o, a, s) for r in self.robots for o in self.objects for a in self.algos for s in self.seeds]

    def to_dict(self) -> dict:
        return {"format": FORMAT, **asdict(self)}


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


def run_campaign(c: Campaign, out: str | os.PathLike, jobs: int = 1, progress: bool = True) -> dict:
    """Run (or resume) every cell of ``c`` into ``out``, ``jobs`` at a time.

    Returns counts ``{"done", "ran", "failed"}``; failed runs are logged (their ``stderr.log``)
    and left for the next call to resume.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    prev = out / "campaign.json"
    if prev.exists():
        old = load_campaign(out)
        if old.params != c.params:
            raise E2RError(f"{out} holds a campaign with other hyper-parameters ({old.params}); use another --out")
    write_json(prev, c.to_dict())
    todo = []
    done = 0
    for robot, obj, algo, seed in c.cells():
        d = run_dir(out, robot, obj, algo, seed)
        state = run_state(d, c.budget)
        if state == "done":
            done += 1
        else:
            todo.append((robot, obj, algo, seed, d, state))
    log.info("campaign %s: %d runs finished, %d to run", out, done, len(todo))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(c.cells()), initial=done, unit="run", dynamic_ncols=True)
    failed = 0

    def one(item) -> tuple[tuple, int, float]:
        robot, obj, algo, seed, d, state = item
        d.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        with open(d / "stderr.log", "ab") as err:
            rc = subprocess.run(run_command(c, d, robot, obj, algo, seed, state), stdout=subprocess.DEVNULL,
                                stderr=err).returncode
        return item, rc, time.perf_counter() - t0

    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futures = [pool.submit(one, item) for item in todo]
        try:
            for fut in as_completed(futures):
                item, rc, wall = fut.result()
                name = "/".join([item[0], item[1], item[2], f"s{item[3]}"])
                if rc != 0:
                    failed += 1
                    log.warning("run %s failed (exit %d, %.0f s); see %s; e2r compare resumes it", name, rc, wall,
                                item[4] / "stderr.log")
                else:
                    log.info("run %s finished in %.0f s", name, wall)
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(failed=failed)
        except KeyboardInterrupt:
            for fut in futures:
                fut.cancel()
            raise
    if bar is not None:
        bar.close()
    return {"done": done, "ran": len(todo) - failed, "failed": failed}
