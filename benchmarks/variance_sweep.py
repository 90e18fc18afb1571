"""Sweep of E2R's explore / refine mutation variances around known successes.

    python benchmarks/variance_sweep.py [--n 40] [--seed 0] [--sigmas 0.05 0.1 0.2 0.4]

The paper gives no variances. E2R's premise is a smooth behavioural landscape around a success:
an *explore* mutation (large sigma on way-point 1, ``--tiny`` on the rest) should keep the grasp
while changing the approach, a *refine* mutation (``--small`` on way-point 1, large sigma on the
rest) should keep the approach while changing the grasp. For each large sigma this script mutates
the stored kuka_claw + pb_mug successes (tests/fixtures) N times with each operator.

The swept value is ``sigma_explore`` for the explore rows and ``sigma_refine`` for the refine
rows. Reported:

* the share of offspring that still succeed;
* the diversity they add: the mean distance of the successful offspring's approach (b4, metres)
  or first contact point (object frame, metres) to their parent's.

The product of the two (expected new diversity per rollout) is what the choice maximises.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from e2r import make_task
from e2r.core.operators import explore_refine_sigmas, gaussian_mutation

FIXTURE = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "kuka_claw_pb_mug.npz"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=40, help="offspring per (sigma, operator)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sigmas", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.4])
    ap.add_argument("--small", type=float, default=0.02)
    ap.add_argument("--tiny", type=float, default=0.01)
    args = ap.parse_args()
    task = make_task("kuka_claw", "pb_mug")
    with np.load(FIXTURE) as d:
        parents = d["success"]
    ref = task.evaluate(parents)
    assert ref.success.all()
    rng = np.random.default_rng(args.seed)
    d = task.genome_dim
    print(f"# variance_sweep  parents={len(parents)} n={args.n} small={args.small} tiny={args.tiny} seed={args.seed}")
    print(f"{'sigma':>11s} {'operator':>8s} {'success':>8s} {'moved (m)':>10s} {'score':>8s}")
    for s in args.sigmas:
        explore, refine = explore_refine_sigmas(d, (d - 1) // 3, s, s, args.small, args.tiny)
        for op, sig, field in (("explore", explore, "b4"), ("refine", refine, "contact_point")):
            idx = rng.integers(0, len(parents), args.n)
            kids = gaussian_mutation(parents[idx], sig, rng)
            out = task.evaluate(kids)
            ok = out.success
            moved = np.linalg.norm(getattr(out, field)[ok] - getattr(ref, field)[idx[ok]], axis=1)
            m = float(moved.mean()) if ok.any() else 0.0
            print(f"{s:11.3f} {op:>8s} {ok.mean():8.2f} {m:10.4f} {ok.mean() * m:8.4f}", flush=True)


if __name__ == "__main__":
    main()
