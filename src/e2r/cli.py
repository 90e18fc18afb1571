"""Command line: ``e2r robots | objects | rollout``.

User errors print one line (``e2r: error: ...``) and exit with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np

from e2r.errors import E2RError
from e2r.registry import DEFAULT_OBJECT, DEFAULT_ROBOT, OBJECTS, ROBOTS

log = logging.getLogger("e2r")


def _cmd_robots(args: argparse.Namespace) -> int:
    for name, spec in sorted(ROBOTS.items()):
        print(f"{name}\t{spec.genome_dim} genes\t{spec.description}")
    return 0


def _cmd_objects(args: argparse.Namespace) -> int:
    for name, spec in sorted(OBJECTS.items()):
        print(f"{name}\t{spec.description}")
    return 0


def _load_genomes(path: str) -> np.ndarray:
    p = Path(path)
    if not p.is_file():
        raise E2RError(f"genome file not found: {p}")
    try:
        g = np.load(p, allow_pickle=False)
    except (ValueError, OSError, EOFError) as exc:
        raise E2RError(f"cannot read {p} as a .npy array of genomes ({exc}); save one with numpy.save") from None
    if not isinstance(g, np.ndarray):
        raise E2RError(f"{p} is not a single .npy array (an .npz archive?); save one with numpy.save")
    return g


def _cmd_rollout(args: argparse.Namespace) -> int:
    from e2r.task import make_task

    task = make_task(args.robot, args.object, assets=args.assets)
    if args.genomes is not None:
        genomes = _load_genomes(args.genomes)
    else:
        if args.random < 1:
            raise E2RError("--random N needs N >= 1")
        genomes = np.random.default_rng(args.seed).uniform(-1.0, 1.0, (args.random, task.genome_dim))
    genomes = task.controller.check(genomes)
    for i, g in enumerate(genomes):  # one line per rollout, printed as soon as it is done
        out = task.evaluate(g[None])
        row = {"index": i, **out.row(0)}
        print(json.dumps(row), flush=True)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="e2r", description="Diverse open-loop grasping repertoires in PyBullet (E2R).")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("robots", help="list the robots").set_defaults(func=_cmd_robots)
    sub.add_parser("objects", help="list the objects").set_defaults(func=_cmd_objects)
    ro = sub.add_parser("rollout", help="roll out genomes and print one JSON line per rollout")
    ro.add_argument("--robot", default=DEFAULT_ROBOT)
    ro.add_argument("--object", default=DEFAULT_OBJECT)
    ro.add_argument("--assets", default=None, help="folder of robot/object packs")
    src = ro.add_mutually_exclusive_group(required=True)
    src.add_argument("--genomes", metavar="FILE.npy", help="(n, d) genomes in [-1, 1]")
    src.add_argument("--random", metavar="N", type=int, help="N uniform random genomes")
    ro.add_argument("--seed", type=int, default=0, help="seed of --random")
    ro.set_defaults(func=_cmd_rollout)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except E2RError as exc:
        print(f"e2r: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("e2r: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
