"""The campaign report (``e2r compare``) and the figures of a campaign or a run (``e2r plot``).

:func:`write_report` reads every run of a campaign directory (layout in :mod:`e2r.runs.campaign`) and
writes, into that directory:

* ``report.md``: per robot, a table per object x algorithm (run success rate with its 95 % Wilson
  interval; repertoire size, approach coverage AC, grasp coverage GC as mean and 95 % Student-t
  interval over the finished seeds; median rollouts to the first success), the E2R-vs-baseline
  Mann-Whitney U p-values beside their Holm-Bonferroni adjusted values (the family: every such test
  of the report), links to the figures and the list of missing runs;
* ``report.json``: every per-run number, the per-run curves against rollouts and the aggregates;
* ``runs.csv``: one row per run (missing runs included, with the reason);
* ``fig1_paths_<robot>_<object>.png`` (successful end-effector paths up to touch, one panel per
  algorithm), ``fig3_success_<robot>.png`` (success rate and repertoire size bars),
  ``fig4_coverage_<robot>_<object>.png`` (AC and GC against rollouts, mean +- std over seeds).

Failed, unfinished and missing runs are left out of every aggregate and test (not counted as 0) and
listed under "Missing runs"; a finished run without a grasp counts, with 0.

Every number is measured at the campaign's budget: successes whose 0-based rollout index is
>= budget (from a run extended beyond it) are left out, so all runs are compared on equal terms.
AC uses the robot's operational-space box (``SceneSpec.op_space()``, 4 cm cells) and GC fraction
the object's surface mesh, both from :func:`e2r.physics.task.make_task` (no simulator is started; YCB
objects need ``$E2R_ASSETS``), sampled as :func:`e2r.runs.run.coverage_tracker` does, so the numbers
agree with the ``approach_coverage`` / ``grasp_coverage`` logged in ``metrics.jsonl``.

:func:`plot` draws the figures only, for a campaign or for a single run directory.
matplotlib is optional: without it :func:`write_report` writes the md/json/csv files and skips the
figures with a warning.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import os
import statistics
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from e2r import metrics
from e2r.assets.packs import SURFACE_SAMPLES
from e2r.runs.campaign import Campaign, load_campaign, read_failure, run_dir
from e2r.errors import E2RError
from e2r.runs.storage import write_json

log = logging.getLogger(__name__)

FORMAT = "e2r.report/1"
CONFIDENCE = 0.95
"""Level of every interval of the report."""
N_CHECKPOINTS = 100
"""Intervals of the common rollout grid of the curves (0..budget)."""
N_PATHS = 250
"""Successful paths drawn per Fig. 1 panel (pooled over seeds, sampled uniformly, seeded)."""
FIG_DPI = 130
METRIC_KEYS = ("repertoire_size", "ac", "gc", "gc_fraction")
TEST_KEYS = ("repertoire_size", "ac", "gc")
"""Metrics compared by the E2R-vs-baseline Mann-Whitney U tests."""
CSV_COLUMNS = ("robot", "object", "algo", "seed", "status", "reason", "budget", "rollouts", "repertoire_size",
               "success", "ac", "gc", "gc_fraction", "n_surface_voxels", "gc_off_surface", "first_success_rollouts",
               "excluded_after_budget", "logged_ac", "logged_gc", "logged_gc_fraction", "robust_criterion",
               "robust_scored", "robust_mean", "robust_share", "robust_count", "robust_diverse", "squeeze_scored",
               "squeeze_share", "wall_s", "dir")
REFERENCE = "e2r"


@dataclass(frozen=True)
class Geometry:
    """What AC and the GC fraction are measured against, for one (robot, object).

    ``box_lo``, ``box_hi`` ``(3,)``: the operational-space box (world frame, m), None when unknown
    (AC is then left out); ``surface_points`` ``(k, 3)``: samples of the object surface (object frame,
    m) from which the surface voxels are taken, None when unknown (no GC fraction); ``note``: why
    something is missing.
    """

    box_lo: np.ndarray | None
    box_hi: np.ndarray | None
    surface_points: np.ndarray | None = None
    note: str | None = None
    scene: dict | None = None
    """Reference geometry for Fig. 1 (:func:`e2r.analysis.viz.draw_scene`): the table top and the object at its spawn pose."""


def task_geometry(robot: str, obj: str) -> Geometry:
    """The geometry of ``robot`` + ``obj`` from :func:`e2r.physics.task.make_task` (no simulator started).

    The surface is :func:`e2r.assets.packs.object_surface_points`, the samples the runs' own
    :func:`e2r.runs.run.coverage_tracker` uses, so the report's GC fraction is the logged one. A task that
    cannot be built (e.g. a YCB object without ``$E2R_ASSETS``) gives no box and a note.
    """
    from e2r.assets.packs import object_surface_points
    from e2r.physics.task import make_task

    try:
        task = make_task(robot, obj)
    except E2RError as exc:
        return Geometry(None, None, None, f"{robot} + {obj}: {exc}; AC and the GC fraction are left out")
    lo, hi = task.robot.scene.op_space()
    try:
        surface = object_surface_points(task.object)
    except E2RError as exc:
        return Geometry(np.asarray(lo, float), np.asarray(hi, float), None,
                        f"{obj}: no grasp-coverage fraction ({exc})", scene_reference(task, None))
    return Geometry(np.asarray(lo, float), np.asarray(hi, float), surface, None, scene_reference(task, surface))


def scene_reference(task, surface: np.ndarray | None, n: int = 800) -> dict:
    """Fig. 1's reference geometry of ``task``: ``table`` (x0, x1, y0, y1, z_top) and ``object``
    (<= n, 3) surface points at the object's spawn pose (world frame, m; the object settles within
    a few millimetres of it), None when the surface is unknown. No simulator is started."""
    sc, o = task.robot.scene, task.object
    (cx, cy), (hx, hy) = sc.table_center_xy, sc.table_half_extents
    out: dict = {"table": (cx - hx, cx + hx, cy - hy, cy + hy, sc.top_z), "object": None}
    if surface is not None and len(surface):
        pts = np.asarray(surface, np.float64)[:: max(1, len(surface) // n)]
        c, s_ = np.cos(o.yaw), np.sin(o.yaw)
        rot = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
        out["object"] = pts @ rot.T + np.array([sc.object_xy[0], sc.object_xy[1], sc.top_z + o.spawn_height])
    return out


class _Geometries:
    """Per-(robot, object) geometry: the caller's, else :func:`task_geometry`, computed once."""

    def __init__(self, given: Mapping[tuple[str, str], Geometry] | None) -> None:
        self._cache: dict[tuple[str, str], Geometry] = dict(given or {})

    def __call__(self, robot: str, obj: str) -> Geometry:
        key = (robot, obj)
        if key not in self._cache:
            self._cache[key] = task_geometry(robot, obj)
            if self._cache[key].note:
                log.warning("%s", self._cache[key].note)
        return self._cache[key]

    def notes(self) -> list[str]:
        return [g.note + "." for g in self._cache.values() if g.note]


def checkpoint_grid(budget: int, n: int = N_CHECKPOINTS) -> np.ndarray:
    """Common rollout checkpoints ``(<= n + 1,)`` int64 from 0 to ``budget`` (rollouts)."""
    return np.unique(np.linspace(0, int(budget), n + 1).round().astype(np.int64))


# ----------------------------------------------------------------------------------------------
# one run


def _missing(reason: str) -> dict:
    return {"status": "missing", "reason": reason}


def _read_summary(d: Path, budget: int | None) -> tuple[dict | None, str | None]:
    """``(summary, None)`` or ``(None, reason)``; ``budget`` None accepts an unfinished run."""
    if not d.is_dir():
        return None, "not run yet (no run directory)"
    failure = read_failure(d)
    if failure is not None:
        return None, (f"failed (exit {failure.get('exit')}): {failure.get('reason')}; see stderr.log; fix the cause "
                      "and run e2r compare again")
    try:
        s = json.loads((d / "summary.json").read_text())
    except FileNotFoundError:
        if (d / "checkpoint.npz").exists():
            return None, "unfinished (a checkpoint, no summary.json yet); e2r compare resumes it"
        return None, "not run yet (no summary.json)"
    except (json.JSONDecodeError, OSError) as exc:
        return None, f"summary.json is unreadable ({exc}); e2r compare reruns it"
    if not isinstance(s, dict):
        return None, "summary.json is not a JSON object"
    if budget is not None:
        try:
            done = bool(s.get("finished")) and int(s.get("budget", 0)) >= budget
        except (TypeError, ValueError):
            done = False
        if not done:
            return None, (f"unfinished ({s.get('rollouts', '?')} of {budget} rollouts, finished={s.get('finished')}); "
                          "e2r compare resumes it")
    return s, None


def _subset(rep, keep: np.ndarray) -> dict[str, np.ndarray]:
    """Arrays of the successes ``keep`` (bool mask ``(n,)``): rollout_index, contact_point, paths."""
    ridx = np.asarray(rep.rollout_index, np.int64)
    cp = np.asarray(rep.contact_point, np.float64).reshape(-1, 3)
    flat = np.asarray(rep.ee_path).reshape(-1, 3)
    off = np.asarray(rep.ee_path_offsets, np.int64)
    if keep.all():
        return {"rollout_index": ridx, "contact_point": cp, "ee_path": flat, "ee_path_offsets": off}
    idx = np.flatnonzero(keep)
    lengths = off[idx + 1] - off[idx]
    new_off = np.zeros(len(idx) + 1, np.int64)
    new_off[1:] = np.cumsum(lengths)
    rows = np.concatenate([np.arange(off[i], off[i + 1]) for i in idx]) if len(idx) else np.zeros(0, np.int64)
    return {"rollout_index": ridx[idx], "contact_point": cp[idx], "ee_path": flat[rows].reshape(-1, 3),
            "ee_path_offsets": new_off}


def _logged(d: Path, budget: int) -> dict:
    """AC, GC and GC fraction of the last ``metrics.jsonl`` record with <= ``budget`` rollouts (None if absent)."""
    out = {"logged_ac": None, "logged_gc": None, "logged_gc_fraction": None}
    try:
        recs = metrics.read_metrics_jsonl(d)
    except E2RError:
        return out
    recs = [r for r in recs if isinstance(r, dict) and int(r.get("rollouts", 0)) <= budget]
    if recs:
        last = recs[-1]
        out.update(logged_ac=last.get("approach_coverage"), logged_gc=last.get("grasp_coverage"),
                   logged_gc_fraction=last.get("grasp_coverage_fraction"))
    return out


def _curves(sub: Mapping[str, np.ndarray], grid: np.ndarray, geom: Geometry) -> dict[str, np.ndarray]:
    """``metrics.repertoire_curves`` on ``grid``; without a box, a dummy one and no ``ac``."""
    if geom.box_lo is None:
        c = metrics.repertoire_curves(sub, grid, np.zeros(3), np.ones(3), cell=1.0,
                                      surface_points=geom.surface_points)
        c.pop("ac")
        return c
    return metrics.repertoire_curves(sub, grid, geom.box_lo, geom.box_hi, surface_points=geom.surface_points)


def _sample_paths(sub: Mapping[str, np.ndarray], rng: np.random.Generator, n: int = N_PATHS) -> list[np.ndarray]:
    """Up to ``n`` of the run's paths ``(len_i, 3)``, a uniform sample in random order."""
    off = sub["ee_path_offsets"]
    m = len(off) - 1
    pick = rng.permutation(m)[:n]
    return [np.asarray(sub["ee_path"][off[i] : off[i + 1]], np.float32).copy() for i in pick]


def evaluate_run(d: Path | str, geom: Geometry | Callable[[], Geometry], budget: int | None = None,
                 grid: np.ndarray | None = None, rng: np.random.Generator | None = None) -> tuple[dict, dict | None]:
    """Measure one run directory ``d`` at ``budget`` rollouts (None: the run's own budget, and an
    unfinished run is accepted). ``geom``: the run's :class:`Geometry`, or a function returning it
    (called only when the run is there).

    Returns ``(record, extra)``. ``record`` (JSON-ready): ``status`` ``"ok"`` or ``"missing"`` (with a
    ``reason``), ``budget``, ``rollouts``, ``repertoire_size`` (successes with rollout index <
    budget), ``success`` (>= 1 of them), ``ac`` (fraction of 4 cm op-space cells, or None),
    ``gc`` (1 cm contact voxels), ``gc_fraction`` (share of surface voxels, or None),
    ``n_surface_voxels``, ``gc_off_surface`` (contact voxels outside the surface voxels, a sanity
    check), ``first_success_rollouts`` (rollouts up to and including the first success,
    or None), ``excluded_after_budget``, the ``logged_*`` values of metrics.jsonl and ``wall_s``.
    ``extra`` (None when missing): ``curve`` (:func:`e2r.metrics.repertoire_curves` on ``grid``,
    default 0..budget) and ``paths`` (up to :data:`N_PATHS` sampled paths, drawn with ``rng``).
    """
    from e2r.runs.repertoire import load_repertoire

    d = Path(d)
    s, reason = _read_summary(d, budget)
    if s is None:
        return _missing(reason), None
    try:
        budget = int(budget if budget is not None else s.get("budget") or s.get("rollouts"))
    except (TypeError, ValueError):
        return _missing("summary.json has no valid budget"), None
    try:
        rep = load_repertoire(d)
    except E2RError as exc:
        return _missing(f"{exc}; e2r compare reruns it"), None
    if callable(geom):
        geom = geom()
    ridx = np.asarray(rep.rollout_index, np.int64).reshape(-1)
    keep = ridx < budget
    sub = _subset(rep, keep)
    n = int(keep.sum())
    if budget == s.get("budget") and n != s.get("successes", n):
        log.warning("%s: repertoire.npz holds %d successes but summary.json says %s", d, n, s.get("successes"))
    ac = None
    if geom.box_lo is not None:
        ac = float(metrics.approach_coverage(sub["ee_path"], geom.box_lo, geom.box_hi,
                                             offsets=sub["ee_path_offsets"]))
    gc = metrics.grasp_coverage(sub["contact_point"], surface_points=geom.surface_points)
    record = {
        "status": "ok", "reason": None, "budget": budget, "rollouts": s.get("rollouts"),
        "repertoire_size": n, "success": metrics.run_success(n), "ac": ac, "gc": gc["count"],
        "gc_fraction": gc["fraction"], "n_surface_voxels": gc["n_surface"], "gc_off_surface": gc["off_surface"],
        "first_success_rollouts": metrics.rollouts_to_first_success(sub["rollout_index"]),
        "excluded_after_budget": int((~keep).sum()), **_logged(d, budget), "wall_s": s.get("wall_s"),
    }
    rob, scores = _run_robustness(rep, keep)
    record.update(rob)
    record["audit"] = _run_audit(d)
    grid = checkpoint_grid(budget) if grid is None else np.asarray(grid, np.int64)
    extra = {"curve": _curves(sub, grid, geom), "paths": _sample_paths(sub, rng or np.random.default_rng(0)),
             "robustness": scores}
    return record, extra


def _run_audit(d: Path) -> dict | None:
    """The totals of the run's ``e2r audit`` (``audit.json``), with its other backend; None without
    one (a corrupt file is a warning: the rest of the report stands)."""
    from e2r.analysis.audit import load_audit

    try:
        doc = load_audit(d)
    except E2RError as exc:
        log.warning("%s", exc)
        return None
    return None if doc is None else {**doc["totals"], "other_backend": doc.get("other_backend")}


AUDIT_COUNTS = ("audited", "reproduced", "frozen", "shake", "squeeze", "pen_over_5mm", "spin_over_2", "other")
"""The audit totals a report sums over a cell's runs."""


def aggregate_audit(records: list[dict]) -> dict | None:
    """Sums of :data:`AUDIT_COUNTS` over the audited runs of a cell, with ``n_runs`` and the other
    backends; None when no run has an audit."""
    audited = [r["audit"] for r in records if r.get("audit")]
    if not audited:
        return None
    out = {k: sum(int(a.get(k) or 0) for a in audited) for k in AUDIT_COUNTS}
    out["n_runs"] = len(audited)
    out["other_backend"] = "/".join(sorted({a["other_backend"] for a in audited if a.get("other_backend")})) or None
    return out


ROBUSTNESS_CRITERIA = ("mdr", "osdr", "jsdr", "fdr")
"""The score the report uses: the first of these a run has (``e2r robustness``)."""
ROBUSTNESS_KEYS = ("robust_criterion", "robust_scored", "robust_mean", "robust_share", "robust_count", "robust_diverse",
                   "squeeze_scored", "squeeze_share")


def _run_robustness(rep, keep: np.ndarray) -> tuple[dict, np.ndarray | None]:
    """Robustness of a run's successes within the budget (``keep``): ``robust_criterion``,
    ``robust_scored`` (grasps with a score), ``robust_mean``, ``robust_share`` (share of the scored
    grasps at or above :data:`e2r.analysis.robustness.ROBUST`), ``robust_count`` (how many) and
    ``robust_diverse`` (1 cm contact voxels of the robust grasps: robust grasps that touch the object
    in different places), ``squeeze_scored`` / ``squeeze_share`` (grasps with an ``open`` verdict,
    and the share of them whose object fell when the gripper opened: squeeze grasps, not hooks or
    supports), and the scores ``(m,)``; all None without a robustness file."""
    from e2r.analysis.robustness import ROBUST

    out: dict[str, Any] = {k: None for k in ROBUSTNESS_KEYS}
    rb = getattr(rep, "robustness", None)
    if rb is None:
        return out, None
    if "open_trials" in rb.arrays:  # squeeze or not: trial 0 of ``open`` is the unperturbed grasp
        first = np.full(len(keep), -1, np.int64)
        first[rb.grasp_index] = np.asarray(rb.arrays["open_trials"])[:, 0]
        seen = keep & (first >= 0)
        out.update(squeeze_scored=int(seen.sum()),
                   squeeze_share=float((first[seen] == 1).mean()) if seen.any() else None)
    crit = next((c for c in ROBUSTNESS_CRITERIA if f"{c}_score" in rb.arrays), None)
    if crit is None:
        return out, None
    score = rb.score(crit, len(keep))
    ok = keep & np.isfinite(score)
    if not ok.any():
        out.update(robust_criterion=crit, robust_scored=0)
        return out, None
    robust = ok & (np.nan_to_num(score, nan=-1.0) >= ROBUST)
    cp = np.asarray(rep.contact_point, np.float64).reshape(-1, 3)[robust]
    out.update(robust_criterion=crit, robust_scored=int(ok.sum()), robust_mean=float(score[ok].mean()),
               robust_share=float(robust.sum() / ok.sum()), robust_count=int(robust.sum()),
               robust_diverse=int(metrics.grasp_coverage(cp)["count"]))
    return out, score[ok]


# ----------------------------------------------------------------------------------------------
# a campaign


_RANGES = {"repertoire_size": (0.0, math.inf), "gc": (0.0, math.inf), "ac": (0.0, 1.0), "gc_fraction": (0.0, 1.0)}
"""Range of each metric: the Student-t bounds are clipped to it (a count is never negative)."""


def _mean_ci(values: list[float], lo_hi: tuple[float, float] = (-math.inf, math.inf)) -> dict | None:
    """``{"mean", "lo", "hi", "std", "n"}`` over seeds: Student-t bounds clipped to ``lo_hi`` (None
    with one value), sample std (None with one value); None for no value."""
    if not values:
        return None
    m, lo, hi = metrics.mean_ci(values, CONFIDENCE)
    std = float(np.std(values, ddof=1)) if len(values) > 1 else None
    if math.isnan(lo):
        return {"mean": m, "lo": None, "hi": None, "std": std, "n": len(values)}
    return {"mean": m, "lo": max(lo, lo_hi[0]), "hi": min(hi, lo_hi[1]), "std": std, "n": len(values)}


def aggregate(records: list[dict]) -> dict:
    """Aggregates of one (robot, object, algo) cell from its per-seed ``records`` (any status).

    ``run_success``: ``{k, n, rate, lo, hi}`` (Wilson); ``repertoire_size``, ``ac``, ``gc``,
    ``gc_fraction``: :func:`_mean_ci` over the finished seeds (bounds clipped to the metric's range,
    e.g. >= 0). Only finished runs (status "ok") enter: failed, unfinished and missing runs are left
    out, not counted as 0 (``n_missing`` / ``missing_seeds`` name them); a finished run without a
    grasp counts, with 0;
    ``first_success_rollouts``: ``{median, n_found, n}`` over the runs that found a success.
    """
    ok = [r for r in records if r["status"] == "ok"]
    out: dict[str, Any] = {"n_runs": len(ok), "n_missing": len(records) - len(ok),
                           "missing_seeds": [r["seed"] for r in records if r["status"] != "ok"],
                           "audit": aggregate_audit(ok)}
    if not ok:
        out.update({"run_success": None, **{k: None for k in METRIC_KEYS}, "first_success_rollouts": None,
                    "robustness": None})
        return out
    k = sum(bool(r["success"]) for r in ok)
    lo, hi = metrics.wilson_interval(k, len(ok), CONFIDENCE)
    out["run_success"] = {"k": k, "n": len(ok), "rate": k / len(ok), "lo": lo, "hi": hi}
    for key in METRIC_KEYS:
        out[key] = _mean_ci([float(r[key]) for r in ok if r[key] is not None], _RANGES[key])
    found = [r["first_success_rollouts"] for r in ok if r["first_success_rollouts"] is not None]
    out["first_success_rollouts"] = {"median": float(statistics.median(found)) if found else None,
                                     "n_found": len(found), "n": len(ok)}
    scored = [r for r in ok if r.get("robust_scored")]
    out["robustness"] = None if not scored else {
        "criterion": "/".join(sorted({r["robust_criterion"] for r in scored})), "n_runs": len(scored),
        "grasps": sum(r["robust_scored"] for r in scored),
        "mean": _mean_ci([r["robust_mean"] for r in scored], (0.0, 1.0)),
        "share": _mean_ci([r["robust_share"] for r in scored], (0.0, 1.0)),
        "count": _mean_ci([float(r["robust_count"]) for r in scored], (0.0, math.inf)),
        "diverse": _mean_ci([float(r["robust_diverse"]) for r in scored], (0.0, math.inf))}
    opened = [r for r in ok if r.get("squeeze_scored")]
    if out["robustness"] is not None or opened:
        out["robustness"] = {**(out["robustness"] or {"criterion": None, "n_runs": 0, "grasps": 0, "mean": None,
                                                      "share": None, "count": None, "diverse": None}),
                             "squeeze_grasps": sum(r["squeeze_scored"] for r in opened),
                             "squeeze": _mean_ci([r["squeeze_share"] for r in opened], (0.0, 1.0))}
    return out


def min_p_value(n1: int, n2: int) -> float:
    """Smallest two-sided p-value :func:`e2r.metrics.mann_whitney` (exact, ties included) can return
    with ``n1`` and ``n2`` runs: ``2 / C(n1 + n2, n1)``, reached when every run of one sample is
    above every run of the other (ties only make the extreme tail heavier). 5 vs 5: 0.0079."""
    return min(1.0, 2.0 / math.comb(n1 + n2, n1))


def significance(runs: list[dict], c: Campaign, reference: str = REFERENCE) -> list[dict]:
    """Mann-Whitney U (two-sided) of ``reference`` against every other algorithm, per robot/object,
    on :data:`TEST_KEYS` over the finished seeds. Empty when ``reference`` is not in the campaign.

    Each row: robot, object, baseline, n_e2r, n_baseline, min_p and per metric
    ``{p, p_holm, mean_e2r, mean_baseline, higher}`` (``higher``: "e2r", "baseline" or "equal"; None
    when a side has no value). ``p_holm``: the Holm-Bonferroni adjusted p-value over the family of
    every test returned (all robots, objects, baselines and metrics with a value; their number is
    :func:`family_size`), so that "adjusted p < 0.05" holds the family-wise error rate at 5 %.
    """
    if reference not in c.algos:
        return []
    by = {}
    for r in runs:
        if r["status"] == "ok":
            by.setdefault((r["robot"], r["object"], r["algo"]), []).append(r)
    rows = []
    for robot in c.robots:
        for obj in c.objects:
            ref = by.get((robot, obj, reference), [])
            for base in c.algos:
                if base == reference:
                    continue
                other = by.get((robot, obj, base), [])
                row: dict[str, Any] = {"robot": robot, "object": obj, "baseline": base, "n_e2r": len(ref),
                                       "n_baseline": len(other),
                                       "min_p": min_p_value(len(ref), len(other)) if ref and other else None}
                for key in TEST_KEYS:
                    a = [float(r[key]) for r in ref if r[key] is not None]
                    b = [float(r[key]) for r in other if r[key] is not None]
                    if not a or not b:
                        row[key] = None
                        continue
                    ma, mb = float(np.mean(a)), float(np.mean(b))
                    row[key] = {"p": metrics.mann_whitney(a, b), "mean_e2r": ma, "mean_baseline": mb,
                                "higher": "equal" if ma == mb else (reference if ma > mb else "baseline")}
                rows.append(row)
    family = [row[key] for row in rows for key in TEST_KEYS if row[key] is not None]
    for t, q in zip(family, metrics.holm([t["p"] for t in family])):
        t["p_holm"] = float(q)
    return rows


def family_size(tests: list[dict]) -> int:
    """Number of tests in the Holm-Bonferroni family of :func:`significance`'s rows."""
    return sum(row[key] is not None for row in tests for key in TEST_KEYS)


@dataclass
class _Data:
    """Everything measured from a campaign (or one run)."""

    runs: list[dict]
    extras: dict[tuple[str, str, str, int], dict]
    grid: np.ndarray
    geometries: _Geometries


def collect(out: Path, c: Campaign, geometry: Mapping[tuple[str, str], Geometry] | None = None) -> _Data:
    """Measure every run of campaign ``c`` in ``out`` (see :func:`evaluate_run`); missing runs are
    recorded as such."""
    geoms = _Geometries(geometry)
    grid = checkpoint_grid(c.budget)
    runs, extras = [], {}
    for i, (robot, obj, algo, seed) in enumerate(c.cells()):
        d = run_dir(out, robot, obj, algo, seed)
        rng = np.random.default_rng([seed, i])
        rec, extra = evaluate_run(d, lambda r=robot, o=obj: geoms(r, o), c.budget, grid, rng)
        rec = {"robot": robot, "object": obj, "algo": algo, "seed": seed, **rec, "dir": str(d.relative_to(out))}
        runs.append(rec)
        if extra is not None:
            extras[(robot, obj, algo, seed)] = extra
        else:
            log.info("run %s is missing: %s", rec["dir"], rec["reason"])
    n_missing = len(runs) - len(extras)
    if n_missing:
        log.warning("%d of %d runs of %s are missing or unfinished; they are left out",
                    n_missing, len(runs), out)
    return _Data(runs, extras, grid, geoms)


def _cells(data: _Data, c: Campaign) -> list[dict]:
    out = []
    for robot in c.robots:
        for obj in c.objects:
            for algo in c.algos:
                recs = [r for r in data.runs if (r["robot"], r["object"], r["algo"]) == (robot, obj, algo)]
                out.append({"robot": robot, "object": obj, "algo": algo, **aggregate(recs)})
    return out


# ----------------------------------------------------------------------------------------------
# figures


def _have_matplotlib() -> bool:
    try:
        import matplotlib  # noqa: F401
        from matplotlib.figure import Figure  # noqa: F401
    except ImportError:
        return False
    return True


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=FIG_DPI, bbox_inches="tight", pad_inches=0.1)  # 3-D axis labels reach past the axes
    log.info("wrote %s", path)
    return path


def _pooled_paths(parts: list[tuple[int, list[np.ndarray]]], rng: np.random.Generator,
                  n: int = N_PATHS) -> list[np.ndarray]:
    """A uniform sample of ``n`` paths from the union of several runs' repertoires, given for each
    run its size and a uniform random-order sample of up to ``n`` of its paths."""
    sizes = np.array([size for size, _ in parts], np.int64)
    total = int(sizes.sum())
    if total == 0:
        return []
    counts = rng.multivariate_hypergeometric(sizes, min(n, total))
    return [p for (_, ps), k in zip(parts, counts) for p in ps[:k]]


def _fig1(paths_by_algo: dict[str, list[np.ndarray]], title: str, scene: dict | None = None,
          totals: dict[str, int] | None = None):
    from e2r.analysis import viz

    fig = viz.plot_paths_panels(paths_by_algo, n=N_PATHS, rng=0, scene=scene, totals=totals)
    fig.suptitle(title, fontsize=11)
    return fig


def viz_count(n: int, noun: str) -> str:
    from e2r.analysis.viz import count_text

    return count_text(n, noun)


def _fig4(curves_by_algo: dict[str, list[dict]], grid: np.ndarray, title: str):
    from matplotlib.figure import Figure

    from e2r.analysis import viz

    curves_by_algo = {k: v for k, v in curves_by_algo.items() if v}
    if not curves_by_algo:
        return None
    have_ac = all("ac" in cv for v in curves_by_algo.values() for cv in v)
    keys = ["ac", "gc"] if have_ac else ["gc"]
    fig = Figure(figsize=(5.2 * len(keys), 3.8), layout="constrained")
    axes = fig.subplots(1, len(keys), squeeze=False)[0]
    for ax, key in zip(axes, keys):
        viz.plot_coverage_curves(curves_by_algo, key, ax=ax, grid=grid)
    fig.suptitle(title)
    return fig


def _fig3(tables: dict[str, dict[str, dict]], robot: str):
    from matplotlib.figure import Figure

    from e2r.analysis import viz

    tables = {o: t for o, t in tables.items() if t}
    if not tables:
        return None
    n_algo = max(len(t) for t in tables.values())
    fig = Figure(figsize=((2.0 + 1.0 * n_algo) * len(tables), 6.5), layout="constrained")
    axes = fig.subplots(2, len(tables), squeeze=False)
    for j, (obj, table) in enumerate(tables.items()):
        viz.plot_success_bars(table, ax=(axes[0, j], axes[1, j]), confidence=CONFIDENCE)
        axes[0, j].set_title(f"{obj}: run success")
        axes[1, j].set_title(f"{obj}: repertoire size")
    fig.suptitle(f"{robot}")
    return fig


def _fig5(scores: dict[str, dict[str, list[np.ndarray]]], robot: str, criterion: str):
    """Per object (panel), per algorithm: the per-grasp robustness scores pooled over seeds (box and
    points), with the share at or above the robust threshold; None without scores."""
    from matplotlib.figure import Figure

    from e2r.analysis.robustness import ROBUST
    from e2r.analysis.viz import _colors

    scores = {o: {a: v for a, v in t.items() if v and sum(len(x) for x in v)} for o, t in scores.items()}
    scores = {o: t for o, t in scores.items() if t}
    if not scores:
        return None
    width = max(6.0, 1.0 + 1.6 * max(len(t) for t in scores.values()) * len(scores))
    fig = Figure(figsize=(width, 4.4), layout="constrained")
    axes = fig.subplots(1, len(scores), squeeze=False)[0]
    rng = np.random.default_rng(0)
    for ax, (obj, table) in zip(axes, scores.items()):
        algos = list(table)
        colors = _colors(algos)
        data = [np.concatenate(table[a]) for a in algos]
        ax.boxplot(data, positions=range(len(algos)), widths=0.5, showfliers=False, medianprops={"color": "k"})
        for i, (a, v) in enumerate(zip(algos, data)):
            ax.scatter(i + rng.uniform(-0.18, 0.18, len(v)), v, s=14, alpha=0.7, color=colors[a], linewidths=0)
            ax.text(i, 1.04, f"{100 * np.mean(v >= ROBUST):.0f} % ≥ {ROBUST}\n({len(v)} grasp{'s' if len(v) != 1 else ''})", ha="center",
                    va="bottom", fontsize=8)
        ax.axhline(ROBUST, color="0.5", lw=0.8, ls="--")
        ax.set_xticks(range(len(algos)), [_label(a) for a in algos])
        ax.set_ylim(-0.05, 1.22)
        ax.set_ylabel(f"{criterion} score (success fraction per grasp)")
        ax.set_title(obj)
    fig.suptitle(f"{robot}: per-grasp robustness (pooled over seeds)")
    return fig


def fig_names(c: Campaign) -> dict[str, str]:
    """Figure file names of a campaign, keyed ``fig1/<robot>/<object>``, ``fig3/<robot>``, ``fig4/...``,
    ``fig5/<robot>`` (robustness, written only when runs have scores)."""
    out = {}
    for robot in c.robots:
        out[f"fig3/{robot}"] = f"fig3_success_{robot}.png"
        out[f"fig5/{robot}"] = f"fig5_robustness_{robot}.png"
        for obj in c.objects:
            out[f"fig1/{robot}/{obj}"] = f"fig1_paths_{robot}_{obj}.png"
            out[f"fig4/{robot}/{obj}"] = f"fig4_coverage_{robot}_{obj}.png"
    return out


def pooled_paths(c: Campaign, data: _Data) -> dict[tuple[str, str, str], list[np.ndarray]]:
    """The Fig. 1 paths of every (robot, object, algorithm): a uniform sample of up to
    :data:`N_PATHS` of the successes pooled over the finished seeds (seeded per robot and object)."""
    ok = {(r["robot"], r["object"], r["algo"], r["seed"]): r for r in data.runs if r["status"] == "ok"}
    out = {}
    for robot in c.robots:
        for oi, obj in enumerate(c.objects):
            rng = np.random.default_rng([c.robots.index(robot), oi])
            for algo in c.algos:
                keys = [(robot, obj, algo, s) for s in c.seeds if (robot, obj, algo, s) in ok]
                out[(robot, obj, algo)] = _pooled_paths([(ok[k]["repertoire_size"], data.extras[k]["paths"])
                                                         for k in keys], rng)
    return out


def write_figures(out: Path, c: Campaign, data: _Data,
                  pooled: dict[tuple[str, str, str], list[np.ndarray]] | None = None) -> dict[str, Path]:
    """Fig. 1, 3, 4 (and 5 with robustness scores) of campaign ``c`` into ``out``; returns the
    written files by key (see :func:`fig_names`). ``pooled``: the Fig. 1 paths
    (:func:`pooled_paths`, computed when None)."""
    names = fig_names(c)
    ok = {(r["robot"], r["object"], r["algo"], r["seed"]): r for r in data.runs if r["status"] == "ok"}
    pooled = pooled_paths(c, data) if pooled is None else pooled
    written: dict[str, Path] = {}
    for robot in c.robots:
        tables: dict[str, dict[str, dict]] = {}
        for obj in c.objects:
            paths, curves, table = {}, {}, {}
            for algo in c.algos:
                keys = [(robot, obj, algo, s) for s in c.seeds if (robot, obj, algo, s) in ok]
                paths[algo] = pooled.get((robot, obj, algo), [])
                curves[algo] = [data.extras[k]["curve"] for k in keys]
                if keys:
                    table[algo] = {"success_runs": sum(ok[k]["success"] for k in keys), "n_runs": len(keys),
                                   "sizes": [ok[k]["repertoire_size"] for k in keys]}
            tables[obj] = table
            if any(curves.values()):
                totals = {a: sum(ok[k]["repertoire_size"] for k in ok if k[:3] == (robot, obj, a)) for a in c.algos}
                n_seeds = len(c.seeds)
                fig = _fig1(paths, f"{robot} + {obj}: successful end-effector paths up to touch\n(pooled over "
                                   f"{viz_count(n_seeds, 'seed')}, up to {N_PATHS} drawn per algorithm)",
                            data.geometries(robot, obj).scene, totals)
                written[f"fig1/{robot}/{obj}"] = _save(fig, out / names[f"fig1/{robot}/{obj}"])
            fig = _fig4(curves, data.grid, f"{robot} + {obj}: coverage against rollouts (mean ± std over seeds)")
            if fig is not None:
                written[f"fig4/{robot}/{obj}"] = _save(fig, out / names[f"fig4/{robot}/{obj}"])
        fig = _fig3(tables, robot)
        if fig is not None:
            written[f"fig3/{robot}"] = _save(fig, out / names[f"fig3/{robot}"])
        rob: dict[str, dict[str, list[np.ndarray]]] = {}
        crits = set()
        for obj in c.objects:
            for algo in c.algos:
                keys = [(robot, obj, algo, s) for s in c.seeds if (robot, obj, algo, s) in ok]
                got = [data.extras[k].get("robustness") for k in keys]
                crits |= {ok[k]["robust_criterion"] for k, g in zip(keys, got) if g is not None}
                rob.setdefault(obj, {})[algo] = [g for g in got if g is not None]
        fig = _fig5(rob, robot, "/".join(sorted(crits)))
        if fig is not None:
            written[f"fig5/{robot}"] = _save(fig, out / names[f"fig5/{robot}"])
    return written


FIGURE_DATA = "figure_data.npz"
"""Beside report.json: what the figures draw that report.json does not hold (the Fig. 1 paths and
the per-grasp robustness scores), so that ``e2r plot`` redraws every figure of a report folder
without its runs (e.g. a report committed without its repertoires)."""


def _save_figure_data(path: Path, data: _Data, pooled: dict[tuple[str, str, str], list[np.ndarray]]) -> None:
    arrays: dict[str, np.ndarray] = {}
    for (robot, obj, algo), paths in pooled.items():
        key = f"{robot}|{obj}|{algo}"
        arrays[f"paths|{key}"] = (np.concatenate(paths).astype(np.float32) if paths else np.zeros((0, 3), np.float32))
        arrays[f"offsets|{key}"] = np.concatenate([[0], np.cumsum([len(p) for p in paths])]).astype(np.int64)
    for (robot, obj, algo, seed), extra in data.extras.items():
        if extra.get("robustness") is not None:
            arrays[f"scores|{robot}|{obj}|{algo}|{seed}"] = np.asarray(extra["robustness"], np.float64)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    os.replace(tmp, path)


def _data_from_report(d: Path, geometry: Mapping[tuple[str, str], Geometry] | None = None) -> tuple[Campaign, _Data, dict[tuple[str, str, str], list[np.ndarray]]]:
    """The campaign, measurements and Fig. 1 paths of a report folder (report.json + figure_data.npz)."""
    try:
        doc = json.loads((d / "report.json").read_text())
        cdoc = dict(doc["campaign"])
        cdoc.pop("format", None)
        c = Campaign(**cdoc)
        with np.load(d / FIGURE_DATA, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        runs = doc["runs"]
        grid = np.asarray(doc["settings"]["curve_checkpoints"], np.int64)
    except FileNotFoundError as exc:
        raise E2RError(f"{exc.filename} is missing: {d} is not a report folder of e2r compare") from None
    except (json.JSONDecodeError, KeyError, TypeError, ValueError, OSError) as exc:
        raise E2RError(f"the report in {d} is corrupt ({type(exc).__name__}: {exc}); write it again with e2r compare "
                       "in its campaign directory") from None
    pooled = {}
    for name, a in arrays.items():
        kind, *key = name.split("|")
        if kind == "paths":
            off = arrays["offsets|" + "|".join(key)]
            pooled[tuple(key)] = [a[off[i] : off[i + 1]] for i in range(len(off) - 1)]
    extras = {}
    for r in runs:
        if r.get("status") != "ok":
            continue
        k = (r["robot"], r["object"], r["algo"], r["seed"])
        curve = {name: np.asarray(v) for name, v in (r.get("curve") or {}).items()}
        score = arrays.get(f"scores|{k[0]}|{k[1]}|{k[2]}|{k[3]}")
        extras[k] = {"curve": curve, "paths": [], "robustness": score}
    return c, _Data(runs, extras, grid, _Geometries(geometry)), pooled


# ----------------------------------------------------------------------------------------------
# files


def _clean(x: Any) -> Any:
    """JSON-ready copy: numpy to Python, NaN/inf to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _label(algo: str) -> str:
    from e2r.analysis.viz import ALGO_LABELS

    return ALGO_LABELS.get(algo, algo)


def _num(v: float | None, digits: int, scale: float = 1.0) -> str:
    return "n/a" if v is None else f"{v * scale:.{digits}f}"


def _ci(agg: dict | None, digits: int, scale: float = 1.0) -> str:
    """``mean [lo, hi]`` (no interval with one seed)."""
    if agg is None:
        return "n/a"
    m = _num(agg["mean"], digits, scale)
    if agg["lo"] is None:
        return m
    return f"{m} [{_num(agg['lo'], digits, scale)}, {_num(agg['hi'], digits, scale)}]"


def _seeds_text(seeds: list[int]) -> str:
    s = sorted(seeds)
    if len(s) > 2 and s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}–{s[-1]} ({len(s)})"
    return f"{', '.join(map(str, s))} ({len(s)})"


def _p_text(t: dict | None) -> str:
    """``p / Holm p (direction)``, bold where the Holm-adjusted p < 0.05."""
    if t is None:
        return "n/a"
    arrow = {"e2r": "E2R higher", "baseline": "baseline higher", "equal": "equal means"}[t["higher"]]
    p = f"{t['p']:.3g} / {t['p_holm']:.3g}"
    return f"**{p}** ({arrow})" if t["p_holm"] < 0.05 else f"{p} ({arrow})"


HOW_TO_READ = (
    "How to read: one row per object and algorithm over its finished seeds, all measured at the budget; "
    "run success = runs with >= 1 grasp, k/n and 95 % Wilson interval; the other columns are the mean over "
    "finished seeds [95 % Student-t interval, clipped at 0; none with one seed]: failed, unfinished and missing "
    "runs are left out, not counted as 0 (they are listed at the end), a finished run without a grasp counts "
    "as 0; AC = % of the 4 cm cells of the operational space visited by successful end-effector paths up to touch; GC = 1 cm object-frame voxels "
    "holding a first contact (count, and % of the object's surface voxels); first success = median rollouts "
    "up to and including the first grasp, over the runs that found one (found/n)."
)


def _markdown(out: Path, c: Campaign, data: _Data, cells: list[dict], tests: list[dict],
              figs: dict[str, Path] | None, notes: list[str]) -> str:
    overrides = ", ".join(f"`{k}={json.dumps(v)}`" for k, v in c.params.items()) or "none (algorithm defaults)"
    n_ok = sum(r["status"] == "ok" for r in data.runs)
    lines = [f"# Campaign report: {out.name}", "",
             f"{len(c.robots)} robot(s) x {len(c.objects)} object(s) x {len(c.algos)} algorithm(s) x "
             f"{len(c.seeds)} seed(s): {n_ok} of {len(data.runs)} runs finished."
             + (f" Extra run arguments: `{' '.join(c.run_args)}`." if c.run_args else ""), ""]
    names = fig_names(c)
    for robot in c.robots:
        lines += [f"## {robot}", "",
                  f"Budget {c.budget} rollouts per run · seeds {_seeds_text(c.seeds)} · hyper-parameter overrides: "
                  f"{overrides}.", "", HOW_TO_READ, "",
                  "| object | algorithm | runs | run success [95 % Wilson] | repertoire size | AC (%) | GC (voxels) "
                  "| GC (% of surface) | rollouts to 1st success |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for cell in cells:
            if cell["robot"] != robot:
                continue
            rs = cell["run_success"]
            runs = f"{cell['n_runs']}" + (f" ({cell['n_missing']} missing)" if cell["n_missing"] else "")
            succ = "n/a" if rs is None else f"{rs['k']}/{rs['n']} = {rs['rate']:.2f} [{rs['lo']:.2f}, {rs['hi']:.2f}]"
            fs = cell["first_success_rollouts"]
            first = "n/a" if fs is None else (
                f"{_num(fs['median'], 0)} ({fs['n_found']}/{fs['n']})" if fs["median"] is not None
                else f"none (0/{fs['n']})")
            lines.append(f"| {cell['object']} | {_label(cell['algo'])} | {runs} | {succ} | "
                         f"{_ci(cell['repertoire_size'], 1)} | {_ci(cell['ac'], 2, 100)} | {_ci(cell['gc'], 1)} | "
                         f"{_ci(cell['gc_fraction'], 1, 100)} | {first} |")
        lines.append("")
        rows = [t for t in tests if t["robot"] == robot]
        if rows:
            lines += ["### E2R against each baseline", "",
                      "Mann-Whitney U over seeds, each cell `p / Holm p`: the two-sided exact p-value, ties "
                      "included, then its Holm-Bonferroni adjusted value over the family of all "
                      f"{family_size(tests)} E2R-vs-baseline tests of this report (every robot, object, baseline "
                      "and metric); bold: adjusted p < 0.05, which holds the family-wise error rate at 5 %. "
                      "`min. p` = 2 / C(n1 + n2, n1) is the smallest raw p these seed counts allow, reached when "
                      "every E2R run is above every baseline run or below it.", "",
                      "| object | baseline | repertoire size | AC | GC | runs (E2R / baseline) | min. p |",
                      "|---|---|---|---|---|---|---|"]
            for t in rows:
                lines.append(f"| {t['object']} | {_label(t['baseline'])} | {_p_text(t['repertoire_size'])} | "
                             f"{_p_text(t['ac'])} | {_p_text(t['gc'])} | {t['n_e2r']} / {t['n_baseline']} | "
                             f"{format(t['min_p'], '.3g') if t['min_p'] is not None else 'n/a'} |")
            lines.append("")
        elif REFERENCE not in c.algos:
            lines += ["No significance tests: E2R is not in this campaign.", ""]
        rcells = [cell for cell in cells if cell["robot"] == robot and cell.get("robustness")]
        if rcells:
            lines += ["### Robustness (e2r robustness)", "",
                      "Per-grasp score = share of perturbed re-evaluations that still succeed (criterion named; mdr: "
                      "object pose, arm-target noise and friction together). Mean over the scored runs [95 % "
                      "Student-t]; robust = score >= 0.8; robust & diverse = 1 cm contact voxels of the robust "
                      "grasps (robust grasps that touch the object in different places); squeeze = share of the grasps "
                      "with an `open` verdict whose object fell when the gripper opened (the rest are hooks or "
                      "supports).", "",
                      "| object | algorithm | criterion | runs scored | grasps scored | mean score | share >= 0.8 "
                      "| robust grasps | robust & diverse (voxels) | squeeze grasps (%) |",
                      "|---|---|---|---|---|---|---|---|---|---|"]
            for cell in rcells:
                rb = cell["robustness"]
                share = _ci(rb["share"], 1, 100)
                squeeze = "n/a" if not rb.get("squeeze_grasps") else f"{_ci(rb['squeeze'], 1, 100)} of {rb['squeeze_grasps']}"
                lines.append(f"| {cell['object']} | {_label(cell['algo'])} | {rb['criterion'] or 'n/a'} | {rb['n_runs']} | "
                             f"{rb['grasps']} | {_ci(rb['mean'], 2)} | {share + ' %' if share != 'n/a' else share} | "
                             f"{_ci(rb['count'], 1)} | {_ci(rb['diverse'], 1)} | {squeeze} |")
            lines.append("")
            if figs is not None and f"fig5/{robot}" in figs:
                lines += [f"![Robustness, {robot}: per-grasp scores by algorithm]({names[f'fig5/{robot}']})", ""]
        acells = [cell for cell in cells if cell["robot"] == robot and cell.get("audit")]
        if acells:
            lines += ["### Grasp audit (e2r audit)", "",
                      "Each audited success re-run on its run's backend: reproduced (it succeeds again at this e2r's "
                      "physics and success rule), still held after 3 s more with the arm frozen, still held after a "
                      "wrist shake at the robot's speed limits, a squeeze (the object falls when the gripper opens), "
                      "fingers deeper than 5 mm in the object, the object spinning faster than 2 rad/s in the closed "
                      "hand, and a success on the other backend (same genome). Counts over the audited successes of "
                      "the audited runs.", "",
                      "| object | algorithm | runs | audited | reproduced | frozen 3 s | wrist shake | squeeze "
                      "| penetration > 5 mm | spin > 2 rad/s | other backend |",
                      "|---|---|---|---|---|---|---|---|---|---|---|"]
            for cell in acells:
                a = cell["audit"]
                other = "n/a" if a["other_backend"] is None else f"{a['other']} ({a['other_backend']})"
                lines.append(f"| {cell['object']} | {_label(cell['algo'])} | {a['n_runs']} | {a['audited']} | "
                             f"{a['reproduced']} | {a['frozen']} | {a['shake']} | {a['squeeze']} | {a['pen_over_5mm']} | "
                             f"{a['spin_over_2']} | {other} |")
            lines.append("")
        if figs is not None:
            key = f"fig3/{robot}"
            if key in figs:
                lines += [f"![Fig. 3, {robot}: run success rate and repertoire size]({names[key]})", ""]
            for obj in c.objects:
                got = [k for k in (f"fig1/{robot}/{obj}", f"fig4/{robot}/{obj}") if k in figs]
                if got:
                    lines += [f"### {obj}", ""]
                if f"fig1/{robot}/{obj}" in got:
                    lines += [f"![Fig. 1, {robot} + {obj}: successful end-effector paths up to touch, purple → "
                              f"yellow in time]({names[f'fig1/{robot}/{obj}']})", ""]
                if f"fig4/{robot}/{obj}" in got:
                    lines += [f"![Fig. 4, {robot} + {obj}: AC and GC against rollouts]({names[f'fig4/{robot}/{obj}']})",
                              ""]
    missing = [r for r in data.runs if r["status"] != "ok"]
    if missing:
        lines += ["## Missing runs", "", f"{len(missing)} run(s) are left out of the tables above:", ""]
        lines += [f"- `{r['dir']}`: {r['reason']}" for r in missing]
        lines.append("")
    if notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in notes] + [""]
    return "\n".join(lines)


def _write_csv(path: Path, runs: list[dict]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(CSV_COLUMNS), extrasaction="ignore")
        w.writeheader()
        for r in runs:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in CSV_COLUMNS})
    os.replace(tmp, path)


def write_report(out: Path | str, campaign: Campaign | None = None, *,
                 geometry: Mapping[tuple[str, str], Geometry] | None = None, figures: bool = True) -> list[Path]:
    """Write ``report.md``, ``report.json``, ``runs.csv`` and the figures of the campaign in ``out``.

    ``campaign`` None: ``load_campaign(out)``. ``geometry``: (robot, object) -> :class:`Geometry`
    to use instead of :func:`task_geometry`. ``figures`` False (or matplotlib missing, with a
    warning) skips the PNGs. Missing or unfinished runs are listed, not fatal. Returns the written
    files (md, json, csv, then the figures).
    """
    out = Path(out)
    c = load_campaign(out) if campaign is None else campaign
    data = collect(out, c, geometry)
    cells = _cells(data, c)
    tests = significance(data.runs, c)
    notes = data.geometries.notes()
    figs: dict[str, Path] | None = None
    pooled = pooled_paths(c, data)
    _save_figure_data(out / FIGURE_DATA, data, pooled)
    if figures:
        if _have_matplotlib():
            figs = write_figures(out, c, data, pooled)
        else:
            log.warning('matplotlib is not installed: the report has no figures (pip install "e2r[viz]")')
            notes.append('No figures: matplotlib is not installed (pip install "e2r[viz]"), then run e2r plot on '
                         'this directory.')
    md = out / "report.md"
    tmp = md.with_name(md.name + ".tmp")
    tmp.write_text(_markdown(out, c, data, cells, tests, figs, notes))
    os.replace(tmp, md)
    runs_json = []
    for r in data.runs:
        key = (r["robot"], r["object"], r["algo"], r["seed"])
        curve = data.extras[key]["curve"] if key in data.extras else None
        runs_json.append({**r, "curve": curve})
    write_json(out / "report.json", _clean({
        "format": FORMAT, "campaign": c.to_dict(), "confidence": CONFIDENCE,
        "settings": {"ac_cell_m": metrics.AC_CELL, "gc_voxel_m": metrics.GC_VOXEL, "fig1_paths": N_PATHS,
                     "surface_samples": SURFACE_SAMPLES, "curve_checkpoints": data.grid},
        "cells": cells, "tests": tests, "runs": runs_json, "notes": notes,
        "multiple_comparisons": {"method": "holm-bonferroni", "m": family_size(tests),
                                 "family": "every E2R-vs-baseline Mann-Whitney test of this report"},
        "figures": sorted(p.name for p in (figs or {}).values()),
    }))
    _write_csv(out / "runs.csv", data.runs)
    return [md, out / "report.json", out / "runs.csv", out / FIGURE_DATA, *(figs or {}).values()]


# ----------------------------------------------------------------------------------------------
# e2r plot


def _plot_run(d: Path, geometry: Mapping[tuple[str, str], Geometry] | None) -> list[Path]:
    """Fig. 1 (one panel) and Fig. 4 (AC/GC against rollouts) of the run in ``d``, written into ``d``."""
    s, reason = _read_summary(d, None)
    if s is None:
        raise E2RError(f"cannot plot {d}: {reason}")
    robot, obj, algo, seed = s.get("robot"), s.get("object"), s.get("algo", "?"), s.get("seed", "?")
    if not robot or not obj:
        raise E2RError(f"{d}/summary.json names no robot/object; rerun the run with e2r run --force")
    geom = _Geometries(geometry)(robot, obj)
    rec, extra = evaluate_run(d, geom, None)
    if extra is None:
        raise E2RError(f"cannot plot {d}: {rec['reason']}")
    title = f"{robot} + {obj}, {_label(algo)} seed {seed}"
    written = [_save(_fig1({algo: extra["paths"]}, f"{title}\nsuccessful end-effector paths up to touch",
                           geom.scene, {algo: rec["repertoire_size"]}), d / "fig1_paths.png")]
    fig = _fig4({algo: [extra["curve"]]}, extra["curve"]["rollouts"], f"{title}: coverage against rollouts")
    written.append(_save(fig, d / "fig4_coverage.png"))
    return written


def plot(dir: Path | str, *, geometry: Mapping[tuple[str, str], Geometry] | None = None) -> list[Path]:
    """The figures of a campaign directory (has ``campaign.json``: those of :func:`write_report`),
    of a report folder without its runs (``report.json`` and ``figure_data.npz``, e.g. a committed
    report: the same figures, redrawn from those two files) or of a run directory (has
    ``summary.json``: ``fig1_paths.png`` and ``fig4_coverage.png``), written into ``dir``. Returns the written files; raises E2RError for any other directory or
    without matplotlib."""
    d = Path(dir)
    if not d.is_dir():
        raise E2RError(f"{d} does not exist or is not a directory; pass the --out of e2r run or e2r compare")
    is_campaign, is_run = (d / "campaign.json").is_file(), (d / "summary.json").is_file()
    is_report = (d / "report.json").is_file() and (d / FIGURE_DATA).is_file() and not (d / "runs").is_dir()
    if is_report:
        if not _have_matplotlib():
            raise E2RError('e2r plot needs matplotlib: pip install "e2r[viz]"')
        c, data, pooled = _data_from_report(d, geometry)
        return list(write_figures(d, c, data, pooled).values())
    if not (is_campaign or is_run):
        hint = " (an unfinished run? resume it with e2r run --resume first)" if (d / "config.json").exists() else ""
        raise E2RError(f"{d} is neither a campaign directory (campaign.json) nor a finished run directory "
                       f"(summary.json){hint}; pass the --out of e2r compare or e2r run")
    if not _have_matplotlib():
        raise E2RError('e2r plot needs matplotlib: pip install "e2r[viz]"')
    if is_campaign:
        c = load_campaign(d)
        return list(write_figures(d, c, collect(d, c, geometry)).values())
    return _plot_run(d, geometry)


def add_plot_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``e2r plot DIR [--assets A]`` to the CLI's subcommands."""
    p = sub.add_parser("plot", help="draw the figures of a campaign (e2r compare --out) or of a run (e2r run --out)",
                       description="A campaign directory gets fig1_paths_*, fig3_success_* and fig4_coverage_* PNGs; "
                                   "a run directory gets fig1_paths.png and fig4_coverage.png. Needs matplotlib.")
    p.add_argument("dir", metavar="DIR", help="campaign or run directory")
    p.add_argument("--assets", default=None,
                   help="asset folder(s) with model files and packs, ':'-separated (default: $E2R_ASSETS)")
    p.set_defaults(func=_cmd_plot)


def _cmd_plot(args: argparse.Namespace) -> int:
    """Print one JSON line ``{"plots": [written files]}``."""
    if args.assets is not None:  # the AC box and object surface come from make_task, which reads $E2R_ASSETS
        from e2r.assets.specs import ASSETS_ENV, asset_folders

        os.environ[ASSETS_ENV] = os.pathsep.join(str(f) for f in asset_folders(args.assets))
    files = plot(args.dir)
    print(json.dumps({"plots": [str(f) for f in files]}))
    return 0
