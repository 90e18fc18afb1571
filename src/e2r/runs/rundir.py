"""What a run directory records about the system it simulated, read in one place, and the one rule
for adding results to it (``e2r run --resume``, ``e2r compare`` keeping or resuming a cell).

A run's ``config.json`` holds ``run`` (robot, object, algorithm, budget, ``sim``) and ``task``, the
task description taken when the run started (``GraspTask.describe()``: backend, backend version,
e2r's physics revision, assets digest, ...). Results of two simulated systems are never mixed.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from e2r.errors import E2RError


@dataclass(frozen=True)
class RunRecord:
    """The parsed ``config.json`` of one run directory."""

    path: Path
    config: dict
    robot: str
    object: str
    backend: str
    """The physics backend the run used (``"pybullet"`` for runs made before it was recorded)."""
    task: dict = field(default_factory=dict)
    """The recorded task description (``{}`` when the run predates it)."""


def read_run(run_dir: str | Path) -> RunRecord:
    """The record of ``run_dir``; E2RError (one line) when it is missing or corrupt."""
    d = Path(run_dir)
    cfg = d / "config.json"
    if not d.is_dir():
        raise E2RError(f"run directory not found: {d}")
    try:
        doc = json.loads(cfg.read_text())
        run = doc["run"]
        robot, obj = run["robot"], run["object"]
        if not isinstance(robot, str) or not isinstance(obj, str):
            raise TypeError("'robot' and 'object' must be names")
        task = doc.get("task") or {}
        if not isinstance(task, dict):
            raise TypeError("'task' must be a table")
        backend = run.get("sim") or task.get("backend") or "pybullet"
        if not isinstance(backend, str):
            raise TypeError("'sim' must be a backend name")
    except FileNotFoundError:
        raise E2RError(f"{cfg} is missing: {d} is not an e2r run directory") from None
    except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError, AttributeError) as exc:
        raise E2RError(f"{cfg} is corrupt ({type(exc).__name__}: {exc})") from None
    return RunRecord(d, doc, robot, obj, backend, task)


def recorded_task(run_dir: str | Path) -> dict:
    """``config.json``'s task description, ``{}`` when there is none to compare with (no or an
    unreadable file: the caller reports those)."""
    try:
        task = json.loads((Path(run_dir) / "config.json").read_text()).get("task") or {}
    except (OSError, json.JSONDecodeError, UnicodeDecodeError, AttributeError):
        return {}
    return task if isinstance(task, dict) else {}


def check_same_system(run_dir: str | Path, then: dict, now: dict, fix: str, release: str = "continue it") -> None:
    """E2RError unless the task described by ``then`` (recorded in ``run_dir``) and ``now`` (a
    ``GraspTask.describe()``) simulate the same system: the same backend, backend version, e2r
    physics revision, success rule and assets digest. ``fix``: the way out named last in the message (e.g.
    ``"start a new run in another DIR"``). A run recorded before a field existed: a missing physics
    revision or success rule is revision 1; a missing version or digest is not checked. ``release``: what
    the user could do with the e2r release that made the run (the last words of a revision change)."""
    if not then:
        return
    d = Path(run_dir)
    b_then, b_now = then.get("backend", "pybullet"), now["backend"]
    if b_then != b_now:
        raise E2RError(f"{d} was run with the {b_then} backend and this is {b_now}: results of two simulators are "
                       f"never mixed; use --sim {b_then}, or {fix}")
    v_then, v_now = then.get("backend_version"), now["backend_version"]
    if v_then is not None and v_then != v_now:
        raise E2RError(f"{d} was run with {v_then} and this is {v_now}; install {v_then.replace(' ', '==')} "
                       f"to continue it, or {fix}")
    r_then, r_now = then.get("physics_revision", 1), now["physics_revision"]
    if r_then != r_now:
        raise E2RError(f"{d} was run at e2r physics revision {r_then} of {b_now} and this e2r simulates revision "
                       f"{r_now} (a deliberate change of the simulated system): results would mix two simulated "
                       f"systems; {fix}, or {release} with the e2r release that made it")
    s_then, s_now = then.get("success_rule", 1), now["success_rule"]
    if s_then != s_now:
        raise E2RError(f"{d} was judged by e2r success rule {s_then} and this e2r judges by rule {s_now} (what counts "
                       f"as a grasp changed): results would mix two definitions of success; {fix}, or {release} "
                       "with the e2r release that made it")
    g_then, g_now = then.get("assets_digest"), now["assets_digest"]
    if g_then is not None and g_then != g_now:
        robot = now.get("robot", {}).get("name", "the robot")
        obj = now.get("object", {}).get("name", "the object")
        raise E2RError(f"{d} was run with assets digest {g_then} but {robot} + {obj} load model files with digest "
                       f"{g_now} now (a model or mesh changed): results would mix two geometries; {fix}")


def warn_if_other_system(run_dir: str | Path, now: dict, what: str = "its grasps are") -> str | None:
    """For commands that re-simulate a run's genomes (replay, export, view, robustness): when the run
    was recorded on another simulated system than ``now`` (a ``GraspTask.describe()``), print one
    warning line to stderr and return it (None when the system is the same or unrecorded)."""
    import sys

    then = recorded_task(run_dir)
    if not then:
        return None
    try:
        check_same_system(run_dir, then, now, "re-run the run with this e2r")
    except E2RError as exc:
        msg = f"e2r: warning: {exc}; {what} re-simulated on this e2r's system and may not reproduce"
        print(msg, file=sys.stderr)
        return msg
    return None


def same_system_siblings(run_dir: str | Path, now: dict) -> tuple[list[str], int] | None:
    """When ``run_dir`` is a cell of an ``e2r compare`` campaign (``DIR/runs/ROBOT/OBJECT/ALGO/sSEED``
    under a ``campaign.json``): the cells of the same robot and object recorded on the system ``now``
    describes (as ``ALGO/sSEED``), and how many such cells there are; None outside a campaign."""
    d = Path(run_dir).resolve()
    if len(d.parents) < 5 or not (d.parents[4] / "campaign.json").is_file() or d.parents[3].name != "runs":
        return None
    same, total = [], 0
    for cell in sorted(d.parents[1].glob("*/s*")):
        then = recorded_task(cell)
        if not then:
            continue
        total += 1
        try:
            check_same_system(cell, then, now, "")
        except E2RError:
            continue
        same.append(f"{cell.parent.name}/{cell.name}")
    return same, total
