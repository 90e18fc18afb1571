"""Does the README's run command find a grasp? It runs ``e2r run ARGS --seed S`` for each seed, one
after the other on the whole machine, and reports per seed the rollout and the wall time of the
first success (read from the run's ``metrics.jsonl``: the wall time of the generation that found
it), the repertoire size and the run's wall and CPU time.

    python benchmarks/readme_run.py --seeds 5 --minutes 5 --out runs/readme -- --budget 3000
    python benchmarks/readme_run.py --seeds 5 --minutes 5 --out runs/readme -- --sim mujoco --robot baxter_2f

Everything after ``--`` goes to ``e2r run`` unchanged (without ``--seed``/``--out``). A run is
stopped (SIGINT: it checkpoints and writes its summary) when it passes ``--minutes``; the verdict
is the number of seeds with a success within ``--minutes`` of wall time. Runs already finished in
``--out`` are read, not re-run.
"""

from __future__ import annotations

import argparse
import json
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path


def first_success_wall(d: Path) -> tuple[int | None, float | None]:
    """(0-based rollout, wall s of its generation) of the run's first success, or (None, None)."""
    try:
        lines = (d / "metrics.jsonl").read_text().splitlines()
    except FileNotFoundError:
        return None, None
    for line in lines:
        m = json.loads(line)
        if m.get("first_success_rollout") is not None:
            return int(m["first_success_rollout"]), float(m["wall_s"])
    return None, None


def children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def one(out: Path, seed: int, run_args: list[str], minutes: float) -> dict:
    d = out / f"s{seed}"
    cpu = None
    if not (d / "summary.json").exists():
        cmd = [sys.executable, "-m", "e2r.cli", "run", *run_args, "--seed", str(seed), "--no-progress",
               "--out", str(d), "--force"]
        c0 = children_cpu()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL)
        try:
            p.wait(timeout=minutes * 60)
        except subprocess.TimeoutExpired:
            p.send_signal(signal.SIGINT)  # e2r run checkpoints and writes summary.json on SIGINT
            p.wait()
        cpu = children_cpu() - c0
    s = json.loads((d / "summary.json").read_text())
    rollout, wall = first_success_wall(d)
    return {"seed": seed, "first_success_rollout": rollout, "first_success_wall_s": wall,
            "successes": s.get("successes"), "rollouts": s.get("rollouts"), "wall_s": s.get("wall_s"),
            "cpu_s": cpu, "finished": s.get("finished")}


def main() -> None:
    argv = sys.argv[1:]
    run_args = argv[argv.index("--") + 1 :] if "--" in argv else []
    argv = argv[: argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--minutes", type=float, default=5.0, help="wall-time limit per run")
    ap.add_argument("--out", default="runs/readme_run")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = [one(out, s, run_args, args.minutes) for s in range(args.seeds)]
    ok = [r for r in rows if r["first_success_wall_s"] is not None and r["first_success_wall_s"] <= args.minutes * 60]
    print(f"# readme_run: e2r run {' '.join(run_args)}  seeds={args.seeds} limit={args.minutes} min "
          f"total wall={(time.perf_counter() - t0) / 60:.1f} min")
    print(f"{'seed':>4s} {'first success (rollout)':>24s} {'at wall s':>10s} {'successes':>10s} {'rollouts':>9s} "
          f"{'wall s':>8s} {'CPU s':>8s}")
    for r in rows:
        fs = "-" if r["first_success_rollout"] is None else str(r["first_success_rollout"])
        at = "-" if r["first_success_wall_s"] is None else f"{r['first_success_wall_s']:.0f}"
        cpu = "-" if r["cpu_s"] is None else f"{r['cpu_s']:.0f}"
        print(f"{r['seed']:>4d} {fs:>24s} {at:>10s} {r['successes']:>10d} {r['rollouts']:>9d} {r['wall_s']:>8.0f} {cpu:>8s}")
    print(f"seeds with a success within {args.minutes:g} min of wall time: {len(ok)} / {len(rows)}")


if __name__ == "__main__":
    main()
