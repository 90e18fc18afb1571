"""Algorithm overhead: E2R's novelty + selection + regeneration per generation against archive
sizes, its share of a generation's wall time, and the memory of a 400k-rollout run's state.

    python benchmarks/overhead.py                      # archives of 10k, 100k, 500k; 400k-run state
    python benchmarks/overhead.py --sizes 10000 --quick

Synthetic outcomes (no simulator in the timed part): 90 % valid, 30 % touching, every injected
success archive row a success with a path of ~220 points. The share of wall time uses the
rollout rate of kuka_claw + pb_mug measured at the start of the same run (serial, one core).
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from e2r.algorithms import ALGORITHMS  # noqa: E402
from e2r.outcome import Outcomes, apply_eligibility, empty_outcomes  # noqa: E402
from e2r.storage import save_tree  # noqa: E402

D, T = 22, 500


def synthetic(n: int, rng: np.random.Generator, success: float = 0.05, touch_len: int = 220) -> Outcomes:
    """Outcomes of ``n`` fake rollouts (descriptors in the claw scene's ranges)."""
    o = empty_outcomes(n, T)
    o.valid[:] = rng.random(n) < 0.9
    o.touched[:] = o.valid & (rng.random(n) < 0.3)
    o.success[:] = o.touched & (rng.random(n) < success / 0.3)
    o.t_touch[:] = np.where(o.touched, rng.integers(touch_len - 40, touch_len + 40, n), -1)
    o.t_close[:] = rng.integers(0, 499, n)
    o.b1[:] = rng.normal([0, 0.1, -0.15], 0.05, (n, 3))
    o.b2[:] = rng.normal([0, 0.1, 0.0], 0.1, (n, 3))
    o.b4[:] = rng.normal([0, 0.0, 0.3], 0.3, (n, 3))
    for q in (o.b3, o.b5):
        v = rng.normal(size=(n, 4))
        q[:] = v / np.linalg.norm(v, axis=1, keepdims=True)
    o.contact_point[:] = rng.normal(0, 0.03, (n, 3))
    for i in np.flatnonzero(o.touched):
        o.ee_path[i, : o.t_touch[i] + 1] = rng.normal(size=(o.t_touch[i] + 1, 3))
    o.lift[:] = 0.0
    return apply_eligibility(o)


def synthetic_successes(n: int, rng: np.random.Generator) -> Outcomes:
    o = synthetic(n, rng)
    o.valid[:] = o.touched[:] = o.success[:] = True
    o.t_touch[:] = rng.integers(180, 260, n)
    o.b2[:] = rng.normal([0, 0.1, 0.0], 0.1, (n, 3))
    v = rng.normal(size=(n, 4))
    o.b3[:] = v / np.linalg.norm(v, axis=1, keepdims=True)
    o.ee_path[:] = np.nan
    for i in range(n):
        o.ee_path[i, : o.t_touch[i] + 1] = 0.0
    return o


def add_in_chunks(algo, n_archive: int, n_success: int, rng: np.random.Generator) -> None:
    """Inject a novelty archive of ``n_archive`` rows and a success archive of ``n_success`` rows."""
    chunk = 20_000
    for a in range(0, n_archive, chunk):
        m = min(chunk, n_archive - a)
        desc = algo.descriptors(synthetic(m, rng))
        algo._archive.append(desc)
    for a in range(0, n_success, chunk):
        m = min(chunk, n_success - a)
        algo._successes.add(rng.uniform(-1, 1, (m, D)), synthetic_successes(m, rng), np.arange(a, a + m), 1)


def make_algo(n_archive: int, n_success: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    algo = ALGORITHMS["e2r"](D, seed=seed)
    g = algo.ask()
    algo.tell(g, synthetic(len(g), rng))
    add_in_chunks(algo, n_archive, n_success, rng)
    return algo, rng


def time_generations(algo, rng, gens: int) -> float:
    """Mean seconds of ask + tell (novelty, archive, selection) over ``gens`` generations,
    regeneration excluded (timed separately)."""
    total = 0.0
    for _ in range(gens):
        algo._restarted_at = algo._generation + 1  # keep regeneration out of this timing
        t0 = time.perf_counter()
        g = algo.ask()
        t1 = time.perf_counter()
        out = synthetic(len(g), rng)
        t2 = time.perf_counter()
        algo.tell(g, out)
        total += (t1 - t0) + (time.perf_counter() - t2)
    return total / gens


def time_regeneration(algo, reps: int) -> float:
    t0 = time.perf_counter()
    for _ in range(reps):
        algo.regenerate()
    return (time.perf_counter() - t0) / reps


def rollout_rate(n: int) -> float:
    from e2r.task import make_task

    task = make_task("kuka_claw", "pb_mug")
    g = np.random.default_rng(0).uniform(-1, 1, (n, task.genome_dim))
    task.evaluate(g[:1])  # build the world outside the timing
    t0 = time.perf_counter()
    task.evaluate(g)
    rate = n / (time.perf_counter() - t0)
    task.close()
    return rate


def state_memory(n_archive: int, n_success: int) -> dict:
    """Peak traced bytes while building the state, checkpointing it and loading it back; file size."""
    tracemalloc.start()
    algo, rng = make_algo(n_archive, n_success)
    built = tracemalloc.get_traced_memory()[0]
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "checkpoint.npz"
        save_tree(path, algo.state_dict(), meta={})
        size = path.stat().st_size
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return {"state_bytes": built, "peak_bytes": peak, "checkpoint_bytes": size}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 500_000])
    ap.add_argument("--gens", type=int, default=5)
    ap.add_argument("--rate-rollouts", type=int, default=20, help="rollouts timed for the rollout rate")
    ap.add_argument("--run-rollouts", type=int, default=400_000)
    ap.add_argument("--run-successes", type=int, nargs="+", default=[20_000, 100_000],
                    help="success-archive sizes assumed for the 400k-rollout run")
    ap.add_argument("--quick", action="store_true", help="2 generations, 1 regeneration, 5 rollouts")
    args = ap.parse_args()
    if args.quick:
        args.gens, args.rate_rollouts = 2, 5
    rate = rollout_rate(args.rate_rollouts)
    gen_rollout_s = 50 / rate
    print(f"rollout rate (kuka_claw + pb_mug, serial, measured now): {rate:.2f} rollouts/s -> "
          f"{gen_rollout_s:.2f} s of rollouts per generation of 50 (1 core)\n")
    print("| archive a | success archive a_s | ask+tell per gen (ms) | regeneration (ms) | per gen incl. "
          "regeneration/G_R (ms) | share of wall, 1 core | share, 2 workers |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for n in args.sizes:
        algo, rng = make_algo(n, n)
        t_gen = time_generations(algo, rng, args.gens)
        t_reg = time_regeneration(algo, 1 if args.quick else 2)
        per = t_gen + t_reg / algo.g_r
        s1 = per / (per + gen_rollout_s)
        s2 = per / (per + gen_rollout_s / 2)
        print(f"| {n:,} | {n:,} | {1e3 * t_gen:.1f} | {1e3 * t_reg:.0f} | {1e3 * per:.1f} | {100 * s1:.2f} % | "
              f"{100 * s2:.2f} % |", flush=True)
        del algo
    gens = (args.run_rollouts - 100) // 50
    n_archive = gens * 10
    print(f"\n400k-rollout run: {gens:,} generations -> novelty archive of {n_archive:,} rows (n_a = 10)")
    print("| successes | state (MB) | peak while checkpointing (MB) | checkpoint file (MB) | ask+tell+regen/G_R (ms) "
          "| share, 1 core | share, 2 workers |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for s in args.run_successes:
        m = state_memory(n_archive, s)
        algo, rng = make_algo(n_archive, s)
        per = time_generations(algo, rng, args.gens) + time_regeneration(algo, 1) / algo.g_r
        print(f"| {s:,} | {m['state_bytes'] / 1e6:.0f} | {m['peak_bytes'] / 1e6:.0f} | {m['checkpoint_bytes'] / 1e6:.0f} "
              f"| {1e3 * per:.1f} | {100 * per / (per + gen_rollout_s):.2f} % | "
              f"{100 * per / (per + gen_rollout_s / 2):.2f} % |", flush=True)
        del algo
    print(f"\nprocess peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
