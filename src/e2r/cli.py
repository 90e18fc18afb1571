"""Command line: ``e2r robots | objects | rollout | run | compare | robustness | select | plot | replay | export | view | assets import-object | decompose``.

User errors print one line (``e2r: error: ...``) and exit with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path

import numpy as np

from e2r.errors import E2RError
from e2r.assets.registry import DEFAULT_OBJECT, DEFAULT_ROBOT, OBJECTS, ROBOTS

log = logging.getLogger("e2r")


def _listing(kind: str, args: argparse.Namespace) -> int:
    """One tab-separated line per robot/object: name, (genes,) source, model files, description."""
    from e2r.assets.registry import SOURCES, model_status, register_folder
    from e2r.assets.specs import asset_folders

    folders = asset_folders(args.assets)
    register_folder(folders)
    table = ROBOTS if kind == "robot" else OBJECTS
    for name, spec in sorted(table.items()):
        status = model_status(spec, folders)
        models = "models: ok" if status == "ok" else f"models: {status}"
        genes = [f"{spec.genome_dim} genes"] if kind == "robot" else []
        print("\t".join([name, *genes, SOURCES.get((kind, name), "python"), models, spec.description]))
    if kind == "object":
        from e2r.assets.packs import BUILTIN_DIR, YCB_ATTRIBUTION

        ycb = [n for n in sorted(table) if SOURCES.get((kind, n)) == "built-in" and "YCB" in table[n].description]
        if ycb:  # the licence asks for attribution wherever the YCB models ship
            print(f"# {', '.join(ycb)}: {YCB_ATTRIBUTION}; provenance and licences: {BUILTIN_DIR / 'NOTICE.md'}")
    return 0


def _cmd_robots(args: argparse.Namespace) -> int:
    return _listing("robot", args)


def _cmd_objects(args: argparse.Namespace) -> int:
    return _listing("object", args)


def _cmd_assets_check(args: argparse.Namespace) -> int:
    """One line per pack: kind, name, ``ok`` or what is wrong; exit 1 when any pack has a problem."""
    from e2r.assets.packs import pack_names
    from e2r.assets.registry import get_object, get_robot, model_status
    from e2r.assets.specs import asset_folders

    folders = asset_folders(args.assets)
    robots, objects = set(ROBOTS), set(OBJECTS)
    for folder in folders:
        r, o = pack_names(folder)
        robots |= set(r)
        objects |= set(o)
    if args.packs:
        entries = []
        for name in args.packs:
            kinds = [k for k, names in (("robot", robots), ("object", objects)) if name in names]
            if not kinds:
                raise E2RError(f"no robot or object pack named {name!r}; robots: {', '.join(sorted(robots))}; "
                               f"objects: {', '.join(sorted(objects))} (packs in an asset folder: --assets DIR)")
            entries += [(k, name) for k in kinds]
    else:
        entries = [("robot", n) for n in sorted(robots)] + [("object", n) for n in sorted(objects)]
    bad = 0
    for kind, name in entries:
        try:
            spec = (get_robot if kind == "robot" else get_object)(name, folders)
            status = model_status(spec, folders)
        except E2RError as exc:
            status = str(exc)
        bad += status != "ok"
        print(f"{kind}\t{name}\t{status}", flush=True)
    if bad:
        print(f"e2r: error: {bad} of {len(entries)} pack(s) have a problem (listed above)", file=sys.stderr)
        return 1
    return 0


def _pieces(n: int) -> str:
    return f"{n} convex piece{'' if n == 1 else 's'}"


def _cmd_import_object(args: argparse.Namespace) -> int:
    from e2r.assets.mesh_import import import_object

    rep = import_object(args.mesh, args.name, args.mass, scale=args.scale, out=args.out, resolution=args.resolution,
                        force=args.force, decomposer=args.decomposer, max_pieces=args.max_pieces)
    sx, sy, sz = (100 * v for v in rep.size)
    err = f"; error vs the mesh: mean {rep.error.mean_mm:.2f} mm, max {rep.error.max_mm:.2f} mm" if rep.error else ""
    print(f"wrote {rep.folder} ({_pieces(rep.pieces)}, {sx:.1f} x {sy:.1f} x {sz:.1f} cm, centre of mass "
          f"{100 * rep.com_height:.1f} cm above its resting face{err}); use it with --assets {args.out} --object {args.name}")
    return 0


def _cmd_decompose(args: argparse.Namespace) -> int:
    import shutil

    from e2r.assets.decompose import decompose_pack
    from e2r.assets.registry import SOURCES, get_object

    folder = Path(args.pack)
    if not folder.is_dir():  # an object name
        spec = get_object(args.pack, args.assets)
        folder = Path(spec.root)
        if not (folder / "object.toml").is_file():
            raise E2RError(f"object {args.pack!r} is not a pack with its own folder (its model is in {spec.root}); "
                           "nothing to decompose")
        if SOURCES.get(("object", spec.name)) == "built-in" and args.out is None:
            raise E2RError(f"{args.pack!r} is a built-in pack (inside the installed package): pass --out DIR to decompose "
                           f"a copy (it then overrides the built-in with --assets DIR), or give the folder {folder}")
    if args.out is not None:
        dest = Path(args.out) / "objects" / folder.name
        if dest.exists() and not args.force:
            raise E2RError(f"{dest} already exists; pick another --out or pass --force")
        shutil.rmtree(dest, ignore_errors=True)
        shutil.copytree(folder, dest)
        folder = dest
    cup = None
    if args.method == "cup":
        cup = {}
        for key, text, conv in (("sectors", args.sectors, int), ("z_cuts", args.z_cuts, float)):
            if text is not None:
                try:
                    vals = tuple(conv(x) for x in text.split(",") if x.strip())
                except ValueError:
                    raise E2RError(f"--{key.replace('_', '-')} must be comma-separated numbers, got {text!r}") from None
                cup[key] = vals[0] if key == "sectors" and len(vals) == 1 else vals
        if args.handle_segments is not None:
            cup["handle_segments"] = args.handle_segments
        if args.handle_tolerance is not None:
            cup["handle_tolerance"] = args.handle_tolerance / 1e3
    elif any(x is not None for x in (args.sectors, args.z_cuts, args.handle_segments, args.handle_tolerance)):
        raise E2RError("--sectors, --z-cuts, --handle-segments and --handle-tolerance are options of --method cup")
    rep = decompose_pack(folder, args.max_pieces, threshold=args.threshold, seed=args.seed, method=args.method, cup=cup,
                         inertia_axes=args.inertia_axes)
    print(f"wrote {folder}/collision.obj: {_pieces(rep.pieces)}; error vs the visual mesh: mean "
          f"{rep.error.mean_mm:.2f} mm, max {rep.error.max_mm:.2f} mm (recorded in {folder}/collision.toml)")
    return 0


def _load_genomes(path: str) -> np.ndarray:
    """A numeric ``.npy`` array read without pickle; E2RError (one line) for anything else."""
    from e2r.runs.storage import npy_problem

    p = Path(path)
    if not p.is_file():
        raise E2RError(f"genome file not found: {p}")
    try:
        g = np.load(p, allow_pickle=False)
    except (ValueError, OSError, EOFError):
        raise E2RError(f"cannot read {p} as genomes: it is {npy_problem(p)}; save an (n, d) float array with "
                       "numpy.save('genomes.npy', array)") from None
    if not isinstance(g, np.ndarray):
        raise E2RError(f"{p} is not a single .npy array (an .npz archive?); save one with numpy.save")
    if g.dtype == bool or not (np.issubdtype(g.dtype, np.integer) or np.issubdtype(g.dtype, np.floating)):
        raise E2RError(f"{p} holds {g.dtype} values ({g.dtype.name}), not numbers; save an (n, d) float array in "
                       "[-1, 1] with numpy.save")
    return g


def _cmd_rollout(args: argparse.Namespace) -> int:
    from e2r.physics.task import make_task

    task = make_task(args.robot, args.object, assets=args.assets, sim=args.sim)
    if args.genomes is not None:
        genomes = _load_genomes(args.genomes)
    else:
        if args.random < 1:
            raise E2RError("--random N needs N >= 1")
        if args.seed < 0:
            raise E2RError(f"--seed must be a non-negative integer (the seed of --random), got {args.seed}")
        genomes = np.random.default_rng(args.seed).uniform(-1.0, 1.0, (args.random, task.genome_dim))
    genomes = task.controller.check(genomes)
    for i, g in enumerate(genomes):  # one line per rollout, printed as soon as it is done
        out = task.evaluate(g[None])
        row = {"index": i, **out.row(0)}
        print(json.dumps(row), flush=True)
    return 0


HYPER_FLAGS = {  # flag -> algorithm keyword
    "mu": "mu", "lambda": "lambda_", "k": "k", "n_a": "n_a", "p_e": "p_e", "g_i": "g_i", "g_r": "g_r", "sigma": "sigma",
}
RUN_KEYS = ("robot", "object", "algo", "budget", "seed", "checkpoint_every", "init_genomes", "sim")


def _parse_value(text: str):
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def _read_toml(path: str) -> dict:
    import tomllib

    p = Path(path)
    try:
        with open(p, "rb") as fh:
            doc = tomllib.load(fh)
    except FileNotFoundError:
        raise E2RError(f"config file not found: {p}") from None
    except tomllib.TOMLDecodeError as exc:
        raise E2RError(f"config file {p} is not valid TOML: {exc}") from None
    unknown = sorted(set(doc) - set(RUN_KEYS) - {"params"})
    if unknown:
        raise E2RError(f"config file {p}: unknown key(s) {unknown}; valid: {', '.join(RUN_KEYS)} and a [params] table")
    if not isinstance(doc.get("params", {}), dict):
        raise E2RError(f"config file {p}: 'params' must be a table of hyper-parameters")
    from e2r.runs.run import _is_int, _shown

    for key in RUN_KEYS:
        if key in doc:
            ok = _is_int(doc[key]) if key in ("budget", "seed", "checkpoint_every") else isinstance(doc[key], str)
            if not ok:
                want = "an integer" if key in ("budget", "seed", "checkpoint_every") else "a name (a string)"
                example = {"budget": "1000", "seed": "0", "checkpoint_every": "5"}.get(key, '"..."')
                raise E2RError(f"config file {p}: {key} must be {want}, got {_shown(doc[key])}; write e.g. "
                               f"{key} = {example}")
    return doc


def _run_config(args: argparse.Namespace):
    from e2r.runs.run import RunConfig

    doc: dict = {"params": {}}
    if args.config:
        doc.update(_read_toml(args.config))
    for key in RUN_KEYS:
        v = getattr(args, key)
        if v is not None:
            doc[key] = v
    params = dict(doc.get("params", {}))
    for flag, kw in HYPER_FLAGS.items():
        v = getattr(args, flag)
        if v is not None:
            params[kw] = v
    for item in args.set or []:
        if "=" not in item:
            raise E2RError(f"--set expects NAME=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        params[k.strip()] = _parse_value(v.strip())
    doc["params"] = params
    try:
        return RunConfig(**doc)
    except TypeError as exc:
        raise E2RError(f"bad run configuration: {exc}") from None


def _cmd_run(args: argparse.Namespace) -> int:
    import time as _time

    from e2r.runs.run import load_run_config, run

    if args.assets is not None:  # run() builds its task with make_task(robot, object): it reads $E2R_ASSETS
        from e2r.assets.specs import ASSETS_ENV, asset_folders

        os.environ[ASSETS_ENV] = os.pathsep.join(str(f) for f in asset_folders(args.assets))
    if args.resume:
        out = Path(args.resume)
        cfg = load_run_config(out)
        if args.sim is not None and args.sim != cfg.sim:
            raise E2RError(f"{out} was run with the {cfg.sim} backend; resume it with --sim {cfg.sim} (a run cannot "
                           f"change backend; start a new run for {args.sim})")
        changed = [k for k in RUN_KEYS if k not in ("budget", "checkpoint_every", "sim") and getattr(args, k) is not None]
        changed += [f"--{f}" for f in HYPER_FLAGS if getattr(args, f) is not None] + (["--set"] if args.set else [])
        if changed or args.config:
            raise E2RError(f"--resume continues {out} with its own config.json; drop {', '.join(changed) or '--config'} "
                           "(only --budget may change)")
        if args.budget is not None:
            cfg.budget = args.budget
        resume = True
        before = _checkpointed_rollouts(out)
    else:
        cfg = _run_config(args)
        stamp = _time.strftime("%Y%m%d-%H%M%S")
        out = Path(args.out) if args.out else Path("runs") / f"{stamp}_{cfg.algo}_{cfg.robot}_{cfg.object}_s{cfg.seed}"
        resume = False
        before = None
    try:
        summary = run(cfg, out, resume=resume, force=args.force, progress=not args.no_progress,
                      executor=args.executor, workers=_workers(args), scheduler=args.scheduler,
                      chunk_size=args.chunk_size, log_file=True, dashboard=args.dashboard)
    except KeyboardInterrupt as exc:
        print(f"e2r: {str(exc) or 'interrupted'}", file=sys.stderr)
        return 130
    if summary["successes"] == 0 and summary["finished"]:
        sim = "" if cfg.sim == "pybullet" else f" --sim {cfg.sim}"
        print(f"e2r: note: no successful grasp in {summary['rollouts']} rollouts; try a bigger budget (e2r run "
              f"--resume {out} --budget N continues this run), another --seed, or look at single rollouts of the scene "
              f"(e2r rollout --robot {cfg.robot} --object {cfg.object}{sim} --random 5)", file=sys.stderr)
    if before is not None and summary["rollouts"] == before:
        print(f"e2r: note: {out} already holds {before} rollouts: a budget of {cfg.budget} leaves no generation to "
              "run, so nothing was simulated (its output files were written again); pass a larger --budget to extend "
              "it", file=sys.stderr)
    print(json.dumps({"out": str(out), **{k: summary[k] for k in ("rollouts", "successes", "first_success_rollout", "wall_s")}}))
    return 0


def _checkpointed_rollouts(out: Path) -> int | None:
    """Rollouts in the checkpoint of run ``out`` (None without a readable one: run() reports it)."""
    from e2r.runs.storage import load_tree

    try:
        return int(load_tree(out / "checkpoint.npz")[1]["rollouts"])
    except Exception:  # missing or damaged: e2r run --resume says so itself
        return None


def _cmd_compare(args: argparse.Namespace) -> int:
    from e2r.runs.campaign import Campaign, load_campaign, run_campaign, validate

    if args.assets is not None:  # every run builds its task from $E2R_ASSETS
        from e2r.assets.specs import ASSETS_ENV, asset_folders

        os.environ[ASSETS_ENV] = os.pathsep.join(str(f) for f in asset_folders(args.assets))
    out = Path(args.out)
    failures: list[dict] = []
    if args.report_only:
        c = load_campaign(out)
    else:
        params = {}
        for item in args.set or []:
            if "=" not in item:
                raise E2RError(f"--set expects NAME=VALUE, got {item!r}")
            k, v = item.split("=", 1)
            params[k.strip()] = _parse_value(v.strip())
        if args.seeds < 1:
            raise E2RError("--seeds K needs K >= 1 (seeds 0..K-1)")
        if args.jobs < 1:
            raise E2RError(f"--jobs must be >= 1 run at once, got {args.jobs}")
        if args.workers is not None and args.workers < 1:
            raise E2RError(f"--workers must be >= 1, got {args.workers}")
        run_args = []
        if args.executor is not None:
            run_args += ["--executor", args.executor]
        run_args += ["--workers", str(args.workers if args.workers is not None else 1)]
        if args.sim is not None:
            run_args += ["--sim", args.sim]
        c = Campaign(robots=args.robots, objects=args.objects, algos=args.algos, seeds=list(range(args.seeds)),
                     budget=args.budget, params=params, run_args=run_args)
        _check_names(c.robots, c.objects)
        validate(c)
        try:
            counts = run_campaign(c, out, jobs=args.jobs, progress=not args.no_progress, force=args.force)
        except KeyboardInterrupt:
            print(f"e2r: interrupted; finished runs are kept and the others checkpointed: run the same command "
                  f"again to resume the campaign in {out}", file=sys.stderr)
            return 130
        failures = counts.pop("failures")
        print(json.dumps({"out": str(out), **counts}), flush=True)
        for f in failures:
            print(f"e2r: run {f['run']} failed: {f['reason']} (see {f['dir']}/stderr.log)", file=sys.stderr)
        if failures:
            print(f"e2r: error: {len(failures)} of {len(c.cells())} run(s) failed; fix the cause, then run the same "
                  "command again: it retries them and keeps the finished runs", file=sys.stderr)
    if not args.no_report:
        from e2r.analysis.report import write_report

        files = write_report(out, c)
        print(json.dumps({"report": [str(f) for f in files]}))
    return 1 if not args.report_only and failures else 0


def _set_assets(args: argparse.Namespace) -> None:
    if getattr(args, "assets", None) is not None:  # tasks are built with make_task(robot, object): $E2R_ASSETS
        from e2r.assets.specs import ASSETS_ENV, asset_folders

        os.environ[ASSETS_ENV] = os.pathsep.join(str(f) for f in asset_folders(args.assets))


def _cmd_robustness(args: argparse.Namespace) -> int:
    from e2r.analysis.robustness import parse_criteria, parse_trials, robustness

    _set_assets(args)
    crits = parse_criteria(args.criteria)
    trials = parse_trials(args.trials, crits)
    try:
        res = robustness(args.dir, crits, trials, seed=args.seed, sample=args.sample, executor=args.executor,
                         workers=_workers(args), scheduler=args.scheduler, chunk_size=args.chunk_size,
                         force=args.force, progress=not args.no_progress, backend=args.sim)
    except KeyboardInterrupt:
        print(f"e2r: interrupted; finished trials are saved in {args.dir}/robustness.npz: run the same command "
              "again to resume", file=sys.stderr)
        return 130
    print(json.dumps(res))
    return 0


def _cmd_audit(args: argparse.Namespace) -> int:
    from e2r.analysis.audit import audit

    _set_assets(args)
    try:
        doc = audit(args.dir, sample=args.sample, seed=args.seed, sim=args.sim, force=args.force,
                    progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f"e2r: interrupted; nothing was written to {args.dir}", file=sys.stderr)
        return 130
    print(json.dumps({"out": str(Path(args.dir) / "audit.json"), **doc["totals"]}))
    return 0


def _cmd_select(args: argparse.Namespace) -> int:
    from e2r.analysis.robustness import select

    res = select(args.dir, args.k, args.out, min_robustness=args.min_robustness, criterion=args.criterion,
                 force=args.force)
    print(json.dumps(res))
    return 0


def _check_names(robots: list[str], objects: list[str]) -> None:
    """Fail before any run on an unknown robot/object or a missing model file."""
    from e2r.physics.task import make_task

    for r in robots:
        for o in objects:
            make_task(r, o)


def _workers(args: argparse.Namespace) -> int:
    """--workers, default: every usable core (1 with --executor serial)."""
    from e2r.runs.executors import default_workers

    if args.workers is not None:
        if args.workers < 1:
            raise E2RError(f"--workers must be >= 1, got {args.workers}")
        return args.workers
    return 1 if args.executor == "serial" else default_workers()


def _executor_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--executor", choices=["serial", "process", "dask"], default=None,
                   help="where rollouts run (default: process pool when --workers > 1, dask with --scheduler)")
    p.add_argument("--workers", type=int, default=None, help="worker processes (default: every usable core)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="join this Dask scheduler (e.g. one started by dask-jobqueue) instead of a local cluster")
    p.add_argument("--chunk-size", dest="chunk_size", type=int, default=None,
                   help="genomes per work message (default: about 4 chunks per worker per batch)")
    p.add_argument("--dashboard", default=None, metavar="ADDRESS",
                   help="start the Dask dashboard of a self-started cluster at ADDRESS (e.g. :8787; default: none)")


def _version() -> str:
    from e2r import __version__

    return __version__


def build_parser() -> argparse.ArgumentParser:
    from e2r.physics import BACKENDS

    parser = argparse.ArgumentParser(prog="e2r",
                                     description="Diverse open-loop grasping repertoires in PyBullet or MuJoCo (E2R).")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    assets_help = "asset folder(s) with model files and packs, ':'-separated (default: $E2R_ASSETS)"
    sim_help = "physics backend (default pybullet, the paper-faithful reference; mujoco is faster)"
    for name, func in (("robots", _cmd_robots), ("objects", _cmd_objects)):
        lp = sub.add_parser(name, help=f"list the {name} (built-in and packs), with whether their model files are found")
        lp.add_argument("--assets", default=None, help=assets_help)
        lp.set_defaults(func=func)
    asp = sub.add_parser("assets", help="make asset packs (see docs/assets.md)")
    asub = asp.add_subparsers(dest="assets_command", required=True)
    chk = asub.add_parser("check", help="check robot and object packs: spec, model files, meshes",
                          description="For each pack (default: every built-in and asset-folder pack): 'ok', or what "
                                      "is wrong (a spec field, a model file that is missing or not valid XML, a "
                                      "missing or empty mesh). Exit status 1 when any pack has a problem.")
    chk.add_argument("packs", nargs="*", metavar="PACK", help="robot or object names (default: all)")
    chk.add_argument("--assets", default=None, help="asset folder(s) with packs, ':'-separated (default: $E2R_ASSETS)")
    chk.set_defaults(func=_cmd_assets_check)
    imp = asub.add_parser("import-object", help="turn an .obj/.stl mesh into an object pack",
                          description="Convex decomposition (V-HACD), inertia at uniform density, URDF re-origined "
                                      "on its resting face, object.toml; written to OUT/objects/NAME/.")
    imp.add_argument("mesh", metavar="MESH", help="the mesh (.obj or .stl)")
    imp.add_argument("--name", required=True, help="pack name (the folder's name)")
    imp.add_argument("--mass", required=True, type=float, help="mass in kg")
    imp.add_argument("--scale", type=float, default=1.0, help="mesh units to metres (default 1)")
    imp.add_argument("--out", default=".", help="asset folder to write into: the pack goes to OUT/objects/NAME (default .)")
    imp.add_argument("--resolution", type=int, default=100_000, help="V-HACD voxels, 10000-16000000 (default 100000)")
    imp.add_argument("--force", action="store_true", help="overwrite an existing pack")
    imp.add_argument("--decomposer", choices=("vhacd", "coacd"), default="vhacd",
                     help="convex decomposition: V-HACD (in pybullet, default) or CoACD (the decompose extra)")
    imp.add_argument("--max-pieces", type=int, default=None, help="CoACD: at most this many convex pieces (default 32)")
    imp.set_defaults(func=_cmd_import_object)
    dec = asub.add_parser("decompose", help="re-derive an object pack's collision geometry from its visual mesh (CoACD, "
                                            "or sectors for a cup)",
                          description="CoACD with a fixed seed, or (--method cup) a deterministic cut of a cup-like mesh "
                                      "into angular sectors per height band and handle wedges; writes collision.obj, the "
                                      "URDF's collision and inertial, and collision.toml (piece count, error vs the visual "
                                      "mesh in mm).")
    dec.add_argument("pack", metavar="PACK", help="an object pack folder, or an object name (then --out is needed "
                                                  "for a built-in one)")
    dec.add_argument("--method", choices=("coacd", "cup"), default="coacd",
                     help="coacd (default; needs --max-pieces) or cup: a body about a vertical axis with a handle")
    dec.add_argument("--max-pieces", type=int, default=None, help="at most this many convex pieces (>= 1); required "
                                                                 "for coacd, an upper bound checked for cup")
    dec.add_argument("--sectors", default=None, help="cup: angular sectors, one count or one per height band, "
                                                     "comma-separated (1: the band is one piece; default 8)")
    dec.add_argument("--inertia-axes", choices=("principal", "object"), default="principal",
                     help="the URDF's inertial frame: principal axes (default) or the object's axes (rpy 0, products "
                          "of inertia dropped, as the shipped YCB packs)")
    dec.add_argument("--z-cuts", default=None, help="cup: heights (mesh units, comma-separated) between the bands")
    dec.add_argument("--handle-segments", type=int, default=None, help="cup: at most this many handle wedges (default 8)")
    dec.add_argument("--handle-tolerance", type=float, default=None,
                     help="cup: halve handle wedges until each is within this many mm of the mesh (default 3.5)")
    dec.add_argument("--threshold", type=float, default=0.05, help="CoACD concavity threshold, 0.01-1 (default 0.05)")
    dec.add_argument("--seed", type=int, default=0, help="CoACD's seed (default 0)")
    dec.add_argument("--out", default=None, help="copy the pack to OUT/objects/NAME first and decompose the copy")
    dec.add_argument("--assets", default=None, help=assets_help)
    dec.add_argument("--force", action="store_true", help="with --out: overwrite an existing pack there")
    dec.set_defaults(func=_cmd_decompose)
    ro = sub.add_parser("rollout", help="roll out genomes and print one JSON line per rollout")
    ro.add_argument("--robot", default=DEFAULT_ROBOT)
    ro.add_argument("--object", default=DEFAULT_OBJECT)
    ro.add_argument("--assets", default=None, help=assets_help)
    src = ro.add_mutually_exclusive_group(required=True)
    src.add_argument("--genomes", metavar="FILE.npy", help="(n, d) genomes in [-1, 1]")
    src.add_argument("--random", metavar="N", type=int, help="N uniform random genomes")
    ro.add_argument("--seed", type=int, default=0, help="seed of --random")
    ro.add_argument("--sim", choices=BACKENDS, default="pybullet", help=sim_help)
    ro.set_defaults(func=_cmd_rollout)
    rn = sub.add_parser("run", help="search for grasps; writes a repertoire into --out",
                        description="Run an algorithm; defaults: e2r on kuka_claw + pb_mug, 1000 rollouts, seed 0.")
    rn.add_argument("--robot")
    rn.add_argument("--object")
    rn.add_argument("--assets", default=None, help=assets_help)
    rn.add_argument("--algo", choices=["e2r", "nsmbs", "ns", "random"])
    rn.add_argument("--budget", type=int, help="rollouts, initial population included (default 1000)")
    rn.add_argument("--seed", type=int)
    rn.add_argument("--sim", choices=BACKENDS, default=None, help=sim_help + "; a resumed run keeps its own")
    rn.add_argument("--out", help="run directory (default runs/<time>_<algo>_<robot>_<object>_s<seed>)")
    rn.add_argument("--config", metavar="FILE.toml", help="run configuration; flags override it")
    rn.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
    rn.add_argument("--force", action="store_true", help="overwrite the run already in --out")
    rn.add_argument("--checkpoint-every", dest="checkpoint_every", type=int, help="generations between checkpoints (5)")
    rn.add_argument("--init-genomes", dest="init_genomes", metavar="FILE.npy",
                    help="seed generation 0 with these (k, genome_dim) genomes in [-1, 1], e.g. stored grasps: "
                         "the first min(k, mu) initial rows, the rest uniform")
    for flag, kw in HYPER_FLAGS.items():
        rn.add_argument(f"--{flag.replace('_', '-')}", dest=flag, type=float if flag in ("p_e", "sigma") else int,
                        help=f"hyper-parameter {kw}")
    rn.add_argument("--set", action="append", metavar="NAME=VALUE", help="any other hyper-parameter (repeatable)")
    rn.add_argument("--no-progress", action="store_true", help="no progress bar")
    _executor_args(rn)
    rn.set_defaults(func=_cmd_run)
    cp = sub.add_parser("compare", help="run every robot x object x algorithm x seed, then write a report",
                        description="A resumable campaign: finished runs are kept, unfinished ones resume. "
                                    "Writes DIR/report.md (+ .json, runs.csv, figures).")
    cp.add_argument("--robots", nargs="+", default=[DEFAULT_ROBOT])
    cp.add_argument("--objects", nargs="+", default=[DEFAULT_OBJECT])
    cp.add_argument("--algos", nargs="+", default=["e2r", "nsmbs", "ns", "random"],
                    choices=["e2r", "nsmbs", "ns", "random"])
    cp.add_argument("--seeds", type=int, default=5, help="K: seeds 0..K-1 (default 5)")
    cp.add_argument("--sim", choices=BACKENDS, default=None, help=sim_help)
    cp.add_argument("--budget", type=int, default=1000, help="rollouts per run (default 1000)")
    cp.add_argument("--out", required=True, help="campaign directory")
    cp.add_argument("--jobs", type=int, default=1, help="runs at once (default 1)")
    cp.add_argument("--assets", default=None, help=assets_help)
    cp.add_argument("--set", action="append", metavar="NAME=VALUE", help="hyper-parameter for every run (repeatable)")
    cp.add_argument("--executor", choices=["serial", "process", "dask"], default=None, help="each run's executor")
    cp.add_argument("--workers", type=int, default=None,
                    help="each run's workers (default 1: --jobs runs at once keep the cores busy)")
    cp.add_argument("--force", action="store_true",
                    help="write the campaign into a non-empty folder that is not one, or run into run folders "
                         "holding other files (those files are kept)")
    cp.add_argument("--report-only", action="store_true", help="only (re)write the report of DIR")
    cp.add_argument("--no-report", action="store_true", help="run, but do not write the report")
    cp.add_argument("--no-progress", action="store_true", help="no progress bar")
    cp.set_defaults(func=_cmd_compare)
    rb = sub.add_parser("robustness", help="score every success of a run under perturbations (domain randomization, "
                                           "shake, gripper opening)",
                        description="Re-evaluates the successes of a run directory under the authors' domain "
                                    "randomization criteria (osdr: object pose, jsdr: arm-target noise, fdr: friction, "
                                    "mdr: all three), a shake-and-pull test and the opening test (open: 1 when the "
                                    "object falls, i.e. a squeeze grasp). Writes DIR/robustness.npz and .json; "
                                    "resumable: run the same command again to continue or to add trials.")
    rb.add_argument("dir", metavar="DIR", help="run directory (e2r run --out)")
    rb.add_argument("--criteria", default=None, help="comma-separated, from osdr,jsdr,fdr,mdr,shake,open (default: all)")
    rb.add_argument("--trials", default=None, metavar="N|NAME=N,...",
                    help="trials per criterion (default: the authors' 200/200/50/100, 1 for shake and open)")
    rb.add_argument("--seed", type=int, default=0, help="seed of the perturbations (default 0)")
    rb.add_argument("--sample", type=int, default=None, metavar="K", help="score K successes drawn at random (seeded)")
    rb.add_argument("--force", action="store_true", help="discard the scores already in DIR and start again")
    rb.add_argument("--sim", default=None, metavar="BACKEND",
                    help="physics backend of the trials (default: the run's, else pybullet)")
    rb.add_argument("--assets", default=None, help=assets_help)
    rb.add_argument("--no-progress", action="store_true", help="no progress line")
    _executor_args(rb)
    rb.set_defaults(func=_cmd_robustness)
    au = sub.add_parser("audit", help="is each success a grasp? what carries it, penetration, spin, a frozen hold, "
                                      "a wrist shake, the gripper opened, the other backend",
                        description="Re-runs the successes of a run directory and examines each with the simulator's "
                                    "read-outs: the links that carry the object and their share of its weight, "
                                    "penetration, contact flicker and the object's spin in the closed hand, 3 s more "
                                    "frozen, a wrist shake at the robot's speed limits, the gripper opened (squeeze or "
                                    "hook/support), and the outcome on the other backend with the reason when it "
                                    "fails. Writes DIR/audit.json and DIR/audit.csv.")
    au.add_argument("dir", metavar="DIR", help="run directory (e2r run --out)")
    au.add_argument("--sample", type=int, default=None, metavar="N", help="audit N successes drawn at random (seeded)")
    au.add_argument("--seed", type=int, default=0, help="seed of the sample (default 0)")
    au.add_argument("--sim", default=None, metavar="BACKEND",
                    help="backend of the transfer column (default: the other one; 'none' to skip it)")
    au.add_argument("--force", action="store_true", help="replace an audit already in DIR")
    au.add_argument("--assets", default=None, help=assets_help)
    au.add_argument("--no-progress", action="store_true", help="no progress line")
    au.set_defaults(func=_cmd_audit)
    se = sub.add_parser("select", help="the K most diverse grasps among the robust ones, as a run directory",
                        description="Farthest-point sampling on the approach and prehension descriptors (b2..b5 and "
                                    "the contact point) among the grasps scoring >= --min-robustness on --criterion; "
                                    "writes a run directory (repertoire, config, summary, scores) that replay, plot "
                                    "and export read.")
    se.add_argument("dir", metavar="DIR", help="run directory with robustness scores (e2r robustness DIR)")
    se.add_argument("--k", type=int, required=True, help="grasps to select")
    se.add_argument("--min-robustness", dest="min_robustness", type=float, default=0.8,
                    help="minimum score (default 0.8; 0: diversity alone, no scores needed)")
    se.add_argument("--criterion", default="mdr", help="score used (default mdr)")
    se.add_argument("--out", required=True, metavar="SUBDIR", help="output run directory (relative: inside DIR)")
    se.add_argument("--force", action="store_true",
                    help="replace the selection already in --out, or write into a non-empty folder")
    se.set_defaults(func=_cmd_select)
    from e2r.export import add_export_parser
    from e2r.export.replay import add_replay_parser
    from e2r.analysis.report import add_plot_parser

    add_plot_parser(sub)
    add_replay_parser(sub)
    add_export_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    for h in logging.getLogger().handlers:  # the console stays quiet unless -v; run.log gets INFO
        h.setLevel(logging.DEBUG if args.verbose else logging.WARNING)
    try:
        return args.func(args)
    except E2RError as exc:
        print(f"e2r: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        print(f"e2r: {str(exc) or 'interrupted'}", file=sys.stderr)
        return 130
    except OSError as exc:  # a file e2r could not read or write: one line, not a traceback
        where = f" {exc.filename}" if exc.filename else ""
        print(f"e2r: error: cannot access{where}: {exc.strerror or exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
