"""Repertoires out of e2r: replays, trajectories for a robot, learning datasets, a browser viewer.

``e2r replay DIR --index I`` re-runs one grasp in the GUI or into a GIF (:mod:`e2r.export.replay`).

``e2r export DIR --format {json,csv,hdf5,lerobot} --out PATH`` re-runs the chosen grasps of the
run in ``DIR`` (all by default; ``--indices``, or ``--select SUBDIR``: the grasps of a selection
written beside the run) and writes, per grasp, the joint-position command at the control rate and
the gripper command, and the measured joints, end-effector and object poses, contact flags,
success and robustness scores (see :mod:`e2r.export.trajectory`, :mod:`e2r.export.writers`,
:mod:`e2r.export.lerobot`). ``e2r view DIR`` writes one HTML page (:mod:`e2r.export.view`).

>>> export("runs/my_run", "hdf5", "grasps.hdf5", indices=[0, 3])  # doctest: +SKIP
{'out': 'grasps.hdf5', 'format': 'hdf5', 'grasps': 2, 'reproduced': 2, ...}
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from e2r.errors import E2RError

FORMATS = ("json", "csv", "hdf5", "lerobot")


def _fail_unwritable(out: Path, why: str) -> E2RError:
    return E2RError(f"cannot write {out} ({why}); choose a writable --out")


def check_output(out: Path, force: bool) -> None:
    """Refuse an existing output (without ``force``) or a folder we cannot write, before simulating."""
    if out.exists() and not force:
        raise E2RError(f"{out} already exists; add --force to replace it or choose another --out")
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except (PermissionError, FileExistsError, NotADirectoryError, OSError) as exc:
        raise _fail_unwritable(out, f"its folder {parent} cannot be created: {exc.strerror or exc}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _fail_unwritable(out, f"permission denied in {parent}")
    probe = parent / f".{out.name}.e2r-probe"
    try:
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise _fail_unwritable(out, exc.strerror or str(exc)) from None


def _writer_class(fmt: str):
    """The writer of ``fmt``; fails (one line, naming the extra to install) before any simulation."""
    if fmt not in FORMATS:
        raise E2RError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}")
    from e2r.export import writers

    if fmt == "json":
        return writers.JsonWriter
    if fmt == "csv":
        return writers.CsvWriter
    if fmt == "hdf5":
        writers._h5py()
        return writers.Hdf5Writer
    from e2r.export.lerobot import writer_class

    return writer_class()


def load_run(run_dir: str | os.PathLike):
    """(robot, object, backend, config.json dict, Repertoire) of one run directory; one-line errors."""
    from e2r.runs.repertoire import load_repertoire
    from e2r.runs.rundir import read_run

    d = Path(run_dir)
    if d.is_dir() and not (d / "config.json").exists() and (d / "campaign.json").exists():
        raise E2RError(f"{d} is a campaign; export one of its runs: {d}/runs/<robot>/<object>/<algo>/s<seed>")
    rec = read_run(d)
    rep = load_repertoire(d)
    return rec.robot, rec.object, rec.backend, rec.config, rep


def pick_indices(d: Path, n: int, indices=None, select=None, rep=None) -> list[int]:
    """Repertoire positions to export: ``indices``, the grasps of selection ``select``, or all.

    ``rep``: the run's repertoire when the caller has loaded it already (else read from ``d``)."""
    if indices is not None and select is not None:
        raise E2RError("give --indices or --select, not both")
    if select is not None:
        from e2r.runs.repertoire import load_repertoire

        s = Path(select)
        s = s if s.is_absolute() or s.exists() else d / s
        if not (s / "repertoire.json").is_file():
            raise E2RError(f"--select {select}: no repertoire in {s}; give a selection made from {d} "
                           "(e.g. e2r select DIR --k K --out SUBDIR)")
        sel = load_repertoire(s)
        mine = {int(r): i for i, r in enumerate((rep if rep is not None else load_repertoire(d)).rollout_index)}
        out = []
        for r in sel.rollout_index:
            if int(r) not in mine:
                raise E2RError(f"selection {s} holds rollout {int(r)}, which is not a success of {d}; "
                               "--select takes a selection made from this run")
            out.append(mine[int(r)])
        return out
    if indices is None:
        return list(range(n))
    picked = [int(i) for i in indices]
    bad = [i for i in picked if not 0 <= i < n]
    if bad:
        raise E2RError(f"grasp index {bad[0]} is out of range: the repertoire holds {n} grasp(s) (0..{n - 1})")
    return picked


def run_meta(task, world, cfg: dict, robot: str, obj: str, d: Path) -> dict:
    """What every export records about the run, the robot and the units."""
    from e2r.export.trajectory import CONTACT_FLAGS, joint_names

    run = cfg.get("run", {})
    return {
        "source": str(d), "robot": robot, "object": obj, "algo": run.get("algo"), "seed": run.get("seed"),
        **joint_names(world),
        "control_period_s": task.sim.time_step * task.robot.sim_steps_per_control,
        "physics_time_step_s": task.sim.time_step,
        "episode_steps": task.episode_steps,
        "gripper_fraction": "0 = open, 1 = closed; gripper joint targets = open + fraction * (closed - open)",
        "gripper_open": list(task.robot.gripper_open), "gripper_closed": list(task.robot.gripper_closed),
        "contact_flags": list(CONTACT_FLAGS),
        "pose": "x, y, z (m), qx, qy, qz, qw, world frame (z up; the table top at z = "
                f"{task.robot.scene.top_z} m)",
        "units": "s, rad (m for prismatic joints), m, quaternions x y z w",
        "versions": cfg.get("versions", {}),
    }


def export(run_dir: str | os.PathLike, fmt: str, out: str | os.PathLike, indices=None, select=None,
           images: tuple[int, int] | None = None, force: bool = False, progress: bool = False) -> dict:
    """Re-run grasps of the run in ``run_dir`` and write them as ``fmt`` to ``out``.

    ``images``: (width, height) of RGB frames from the fixed replay camera, one per measured state
    (hdf5 and lerobot only; about 5 ms per 64x64 frame). Returns a summary dict (counts, seconds).
    Raises E2RError (one line) on a bad run, an empty repertoire, an unknown format, an unwritable
    ``out`` or a missing optional dependency, before any simulation.
    """
    from e2r.export.robustness import robustness_scores
    from e2r.physics.task import make_task

    Writer = _writer_class(fmt)
    d, out = Path(run_dir), Path(out)
    robot, obj, backend, cfg, rep = load_run(d)
    n = len(rep)
    if n == 0:
        raise E2RError(f"the repertoire in {d} is empty: the run found no successful grasp to export; run it longer "
                       "(e2r run --resume DIR --budget N) or export another run")
    chosen = pick_indices(d, n, indices, select, rep=rep)
    if not chosen:
        raise E2RError("no grasp selected: --indices/--select picked none")
    if images is not None and fmt in ("json", "csv"):
        raise E2RError("--images goes into learning datasets: use --format hdf5 or lerobot")
    check_output(out, force)
    t0, c0 = time.perf_counter(), time.process_time()
    from e2r.runs.rundir import warn_if_other_system

    task = make_task(robot, obj, sim=backend)
    warn_if_other_system(d, task.describe())
    if rep.genome.shape[1] != task.genome_dim:
        raise E2RError(f"the repertoire in {d} holds genomes of {rep.genome.shape[1]} genes, but {robot} takes "
                       f"{task.genome_dim}: it belongs to another robot or e2r version")
    from e2r.export.trajectory import drawing_world, record_grasp

    scores = robustness_scores(d, n)
    world = task.world
    view = drawing_world(world)  # names the joints, draws the camera's images and the link frames
    camera = None
    if images is not None:
        from e2r.export.replay import _Camera

        camera = _Camera(view, images)
    meta = run_meta(task, view, cfg, robot, obj, d)
    meta["backend"] = backend
    meta["robustness_criteria"] = sorted(scores)
    tmp = out.with_name(out.name + ".partial")
    _remove(tmp)
    reproduced = 0
    try:
        w = Writer(tmp, meta)
        for k, i in enumerate(chosen):
            rec = record_grasp(world, rep.genome[i], index=i, stored_t_touch=int(rep.t_touch[i]), camera=camera,
                               view=view)
            reproduced += rec.reproduced
            row = {"rollout_index": int(rep.rollout_index[i]), "generation": int(rep.generation[i]),
                   **{f"robustness_{c}": (None if np.isnan(v[i]) else float(v[i])) for c, v in scores.items()}}
            w.add(rec, row)
            if progress:
                print(f"\rexport: {k + 1}/{len(chosen)} grasps", end="", file=sys.stderr, flush=True)
        w.close()
        if progress:
            print(file=sys.stderr)
        if out.exists():
            _remove(out)
        tmp.replace(out)
    except BaseException:
        _remove(tmp)
        raise
    finally:
        if view is not world:
            view.close()
        task.close()
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file()) if out.is_dir() else out.stat().st_size
    return {"out": str(out), "format": fmt, "grasps": len(chosen), "reproduced": int(reproduced),
            "bytes": int(size), "wall_s": round(time.perf_counter() - t0, 2),
            "cpu_s": round(time.process_time() - c0, 2)}


def _remove(p: Path) -> None:
    if p.is_dir():
        shutil.rmtree(p)
    elif p.exists():
        p.unlink()


# ------------------------------------------------------------------------------------------------
# command line (registered by e2r.cli)
def _parse_indices(text: str) -> list[int]:
    """``0,3,5-8`` -> [0, 3, 5, 6, 7, 8]."""
    out: list[int] = []
    try:
        for part in text.replace(" ", "").split(","):
            if not part:
                continue
            if "-" in part[1:]:
                a, b = part.split("-", 1) if not part.startswith("-") else (part, None)
                if int(b) < int(a):
                    raise E2RError(f"--indices range {part} is empty (it ends before it starts); write {b}-{a}")
                out.extend(range(int(a), int(b) + 1))
            else:
                out.append(int(part))
    except (TypeError, ValueError):
        raise E2RError(f"--indices expects grasp numbers like 0,3,5-8, got {text!r}") from None
    return out


def add_export_parser(sub) -> None:
    """Add the ``export`` and ``view`` subcommands to the CLI's subparsers ``sub``."""
    ep = sub.add_parser("export", help="re-run grasps and write trajectories or a learning dataset",
                        description="Re-run the grasps of the run in DIR and write, per grasp, the joint-position "
                                    "and gripper commands at the control rate and the measured joints, end-effector "
                                    "and object poses, contacts, success and robustness scores.")
    ep.add_argument("dir", metavar="DIR", help="run directory (with config.json and repertoire.npz)")
    ep.add_argument("--format", required=True, metavar="{" + ",".join(FORMATS) + "}",
                    help="json/csv: a folder of per-grasp files; hdf5: one robomimic-style file; lerobot: a LeRobot "
                         "dataset folder")
    ep.add_argument("--out", required=True, metavar="PATH", help="output file (hdf5) or folder")
    grp = ep.add_mutually_exclusive_group()
    grp.add_argument("--indices", metavar="I,J,K-L", default=None, help="grasps to export (0-based; default: all)")
    grp.add_argument("--select", metavar="SUBDIR", default=None,
                     help="export the grasps of a selection (a run directory made from DIR, e.g. by e2r select)")
    ep.add_argument("--images", metavar="WxH", default=None,
                    help="add RGB frames from a fixed camera, one per state (hdf5, lerobot), e.g. 84x84")
    ep.add_argument("--force", action="store_true", help="replace PATH if it exists")
    ep.add_argument("--no-progress", action="store_true", help="no progress line")
    ep.add_argument("--assets", default=None,
                    help="asset folder(s) with model files and packs, ':'-separated (default: $E2R_ASSETS)")
    ep.set_defaults(func=_cmd_export)
    from e2r.export.view import add_view_parser

    add_view_parser(sub)


def _set_assets(assets) -> None:
    if assets is not None:
        from e2r.assets.specs import ASSETS_ENV, asset_folders

        os.environ[ASSETS_ENV] = os.pathsep.join(str(f) for f in asset_folders(assets))


def _cmd_export(args: argparse.Namespace) -> int:
    from e2r.export.replay import _parse_size

    _set_assets(args.assets)
    size = None if args.images is None else _parse_size(args.images, "--images")
    if size is not None and not all(16 <= v <= 1024 for v in size):
        raise E2RError(f"--images must be 16..1024 pixels a side, got {args.images}")
    indices = None if args.indices is None else _parse_indices(args.indices)
    res = export(args.dir, args.format, args.out, indices=indices, select=args.select, images=size,
                 force=args.force, progress=not args.no_progress)
    print(json.dumps(res), flush=True)
    return 0
