"""Stored successes re-run on this e2r: how many still succeed, and how many bit for bit.

    python benchmarks/stored_rollouts.py CAMPAIGN_DIR

Every run of the campaign (``CAMPAIGN_DIR/runs/<robot>/<object>/<algo>/s<seed>``) has its
repertoire's genomes rolled out again on the run's backend by this e2r; a success is bit-identical
when it succeeds with the stored t_touch and b1. This is how a deliberate change of the simulated
system (a physics revision) is judged on stored rollouts; random rollouts: backend_parity.py.
Prints one line per run (stored, still successes, bit-identical), the totals per algorithm and overall.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from e2r import load_repertoire, make_task
from e2r.runs.rundir import read_run


def stored_runs(root: Path, pattern: str = "runs/*/*/*/s*/config.json"):
    """(run record, repertoire) of every run under ``root`` (its config.json matching ``pattern``; the
    default: a campaign's runs) whose repertoire holds a success, in path order."""
    for cfg in sorted(root.glob(pattern)):
        rec = read_run(cfg.parent)
        rep = load_repertoire(rec.path)
        if len(rep):
            yield rec, rep


def main() -> None:
    root = Path(sys.argv[1])
    tasks = {}
    per: dict[str, list[int]] = {}
    for rec, rep in stored_runs(root):
        key = (rec.robot, rec.object, rec.backend)
        if key not in tasks:
            tasks[key] = make_task(rec.robot, rec.object, sim=rec.backend)
        out = tasks[key].evaluate(np.asarray(rep.genome))
        same = out.success & (out.t_touch == rep.t_touch) & np.all(out.b1 == rep.b1, axis=1)
        row = [len(rep), int(out.success.sum()), int(same.sum())]
        acc = per.setdefault(str(rec.config["run"].get("algo", "?")), [0, 0, 0])
        for k in range(3):
            acc[k] += row[k]
        print(rec.path.relative_to(root), *row, flush=True)
    tot, succ, ident = (sum(v[k] for v in per.values()) for k in range(3))
    print("per algo (stored, still success, bit-identical):", per)
    print(f"total {tot} stored, {succ} still succeed ({100 * succ / max(tot, 1):.1f} %), {ident} bit-identical")


if __name__ == "__main__":
    main()
