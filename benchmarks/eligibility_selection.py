"""What the eligibility convention changes in E2R's first selection (real PyBullet, kuka_claw + pb_mug).

    python benchmarks/eligibility_selection.py --seed 0 --workers 2

Generation 0 (mu = 100 uniform genomes) and generation 1's offspring (lambda = 50) are the same
under both conventions (the parents are drawn uniformly); they are rolled out once. Then the first
survivor selection (multiBCSel over population + offspring) is made under ``"qd_grasp"`` (default,
the authors' E2R code) and under ``"morel"`` (Morel et al.'s NSMBS code). Prints, per convention:
the eligible count per descriptor in the pool, the distinct finite novelty values per descriptor,
and how many of the 100 survivors are offspring (a selection that ties everywhere keeps pool rows
in index order, population first), and how many survivors the two selections share.
"""

from __future__ import annotations

import argparse

import numpy as np

from e2r import make_task
from e2r.algorithms import E2R
from e2r.runs.executors import ProcessExecutor


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2, help="rollout processes (results do not depend on it)")
    args = ap.parse_args()
    task = make_task("kuka_claw", "pb_mug")
    algos = {c: E2R(task.genome_dim, seed=args.seed, eligibility=c) for c in ("qd_grasp", "morel")}
    ex = ProcessExecutor(task, workers=args.workers)
    g0 = algos["qd_grasp"].ask()
    out0 = ex.evaluate(g0)
    for c, a in algos.items():
        np.testing.assert_array_equal(a.pending_genomes if c == "qd_grasp" else a.ask(), g0)
        a.tell(g0, out0)
    g1 = algos["qd_grasp"].ask()
    out1 = ex.evaluate(g1)
    ex.close()
    print(f"# seed {args.seed}: generation 0: {int(out0.valid.sum())} valid, {int(out0.touched.sum())} touched, "
          f"{int(out0.success.sum())} successes; generation 1 offspring: {int(out1.touched.sum())} touched, "
          f"{int(out1.success.sum())} successes")
    for c, a in algos.items():
        np.testing.assert_array_equal(a.pending_genomes if c == "qd_grasp" else a.ask(), g1)
        pool = type(out0).concatenate([out0, out1])
        desc = a.descriptors(pool)
        nov = a._novelty(desc)  # what tell() computes (the archive is still empty)
        info = a.tell(g1, out1)
        elig = {n: int(np.isfinite(d).all(axis=1).sum()) for n, d in desc.items()}
        distinct = {n: len(np.unique(np.round(v[np.isfinite(v)], 12))) for n, v in nov.items()}
        print(f"{c:9s} eligible in pool of 150: {elig}; distinct novelty values: {distinct}; "
              f"offspring among the 100 survivors: {int(info['survived'].sum())}")
    pops = [{tuple(r) for r in a.population} for a in algos.values()]
    print(f"survivors common to both conventions: {len(pops[0] & pops[1])} of {len(algos['qd_grasp'].population)}")
    task.close()


if __name__ == "__main__":
    main()
