"""Re-judge the committed runs under success rule 2 (the object held by the hand only).

For every run directory under the given folders (default: docs/results), every stored success is
re-run on the run's backend under today's rule (2), and, when the run was made at another physics
revision or backend version, also under rule 1 (the same world with every link counted as a hand
link: rule 1 is rule 2 without the hand-link condition); at the same revision rule 1 reproduces
every stored success bit for bit, so that re-run is skipped. Prints per
run: stored successes, how many still succeed under rule 1 at today's physics (a run made at an
older physics revision may drift), how many rule 2 keeps, and each success rule 2 loses with the
robot links touching the object at T and the reason.

    python benchmarks/success_rule.py [FOLDER ...] [--sample N] [--seed S]

Prints CPU seconds per rollout, the CPU of the rule-2 re-runs against the rule-1 re-runs of the
same genomes (measured in this run, where both are made), and the peak resident memory.
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ALL_LINKS = frozenset(range(-1, 1000))
"""A hand of every link: rule 1."""


def runs_under(folder: Path):
    for rep in sorted(folder.rglob("repertoire.json")):
        if (rep.parent / "config.json").is_file():
            yield rep.parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folders", nargs="*", default=[str(ROOT / "docs" / "results")])
    ap.add_argument("--sample", type=int, default=None, help="re-judge N successes per run (seeded), not all")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if a.sample is not None and a.sample < 1:
        print("success_rule.py: --sample N needs N >= 1", file=sys.stderr)
        return 2
    from e2r.analysis.audit import explain_rollout
    from e2r.errors import E2RError
    from e2r.physics.task import make_task
    from e2r.runs.repertoire import load_repertoire
    from e2r.runs.rundir import read_run

    tasks: dict = {}
    total = {"stored": 0, "rule1": 0, "rule2": 0, "lost": [], "cpu1": 0.0, "cpu2": 0.0}
    cpu0, n_roll = time.process_time(), 0
    for folder in map(Path, a.folders):
        if not folder.is_dir():
            print(f"success_rule.py: no such folder {folder}", file=sys.stderr)
            return 2
        for run in runs_under(folder):
            try:
                rec, rep = read_run(run), load_repertoire(run)
            except E2RError as exc:
                print(f"skip {run}: {exc}")
                continue
            idx = np.arange(len(rep))
            if a.sample is not None and len(rep) > a.sample:
                idx = np.sort(np.random.default_rng([a.seed, 0x5E1]).choice(len(rep), a.sample, replace=False))
            key = (rec.robot, rec.object, rec.backend)
            if key not in tasks:
                tasks[key] = make_task(rec.robot, rec.object, backend=rec.backend)
            w = tasks[key].world
            g = rep.genome[idx]
            c0 = time.process_time()
            rule2 = w.evaluate(g).success
            c2 = time.process_time() - c0
            n_roll += len(g)
            now = tasks[key].describe()
            same = all(rec.task.get(k, 1 if k == "physics_revision" else None) == now[k]
                       for k in ("physics_revision", "backend_version"))
            if same:  # the same simulated system: rule 1 reproduces every stored success (bit-identical)
                rule1 = np.ones(len(g), bool)
            else:
                hand, w.hand = w.hand, ALL_LINKS
                try:
                    c0 = time.process_time()
                    rule1 = w.evaluate(g).success
                    total["cpu1"] += time.process_time() - c0
                    total["cpu2"] += c2  # the same genomes under both rules, alternating per run
                finally:
                    w.hand = hand
                n_roll += len(g)
            lost = []
            for i in np.flatnonzero(rule1 & ~rule2):
                out, at_T, _ = explain_rollout(w, g[i])
                lost.append({"index": int(idx[i]), "links_at_T": at_T["links"] if at_T else None,
                             "hand": sorted(w.hand), "success_now": bool(out.success[0])})
                n_roll += 1
            rel = run.relative_to(ROOT) if run.is_relative_to(ROOT) else run
            print(json.dumps({"run": str(rel), "backend": rec.backend,
                              "physics_revision": rec.task.get("physics_revision", 1), "stored": len(idx),
                              "rule1_now": int(rule1.sum()), "rule2_now": int(rule2.sum()), "lost": lost}))
            total["stored"] += len(idx)
            total["rule1"] += int(rule1.sum())
            total["rule2"] += int(rule2.sum())
            total["lost"] += [f"{rel}#{x['index']}" for x in lost]
    for t in tasks.values():
        t.close()
    cpu = time.process_time() - cpu0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"total_stored": total["stored"], "rule1_now": total["rule1"], "rule2_now": total["rule2"],
                      "lost_to_rule2": total["lost"], "rollouts": n_roll,
                      "cpu_s_per_rollout": round(cpu / max(n_roll, 1), 4),
                      "rule2_vs_rule1_cpu": round(total["cpu2"] / total["cpu1"], 3) if total["cpu1"] else None,
                      "peak_rss_mib": round(peak, 1)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
