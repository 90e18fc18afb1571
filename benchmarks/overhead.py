"""Algorithm overhead: E2R's novelty + selection + regeneration per generation against archive
sizes, old code path against new one, its share of a generation's time at the fastest physics
backend's rollout rate, and the peak memory of a 400k-rollout run.

    python benchmarks/overhead.py                      # archives of 10k, 100k, 500k; 400k-run states
    python benchmarks/overhead.py --sizes 10000 --quick
    python benchmarks/overhead.py --sim pybullet mujoco   # rollout rates of both; the fastest sets the share

Everything is CPU time (``time.process_time``: every thread of this process), because the
machine is shared: the wall time of one process is not its cost. "old" is the e2r 0.1 code path
(``algo.reference_knn = True``: a k-d tree over population + archive rebuilt at every generation,
all-against-all novelty of the success archive at every regeneration), "new" the kept trees and
the incremental regeneration; both run on the same algorithm object, alternating generation by
generation and regeneration by regeneration, so that load changes hit both alike.

Synthetic outcomes (no simulator in the timed part): 90 % valid, 30 % touching, a success rate
equal to the scenario's successes / rollouts; every injected success archive row a success with
a path of ~220 points. The rollout rate is measured at the start of the same run (CPU seconds per
kuka_claw + pb_mug rollout, serial, after the world is built) for each backend of ``--sim``; the
share uses the fastest: ``t_algo / (t_algo + 50 t_rollout / workers)`` (the algorithm runs between
batches, while the workers wait). Regeneration happens every G_R = 10 generations; a "new"
regeneration is timed after 10 generations' new successes. The first regeneration after a start
or a resume builds the kept success novelty from scratch (reported apart).

Peak memory: peak RSS (VmHWM) of a fresh process that builds the 400k-rollout state, runs 30
generations and 2 regenerations on one path (the new one: kept trees included) and writes a
checkpoint.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from e2r.algorithms import ALGORITHMS  # noqa: E402
from e2r.outcome import Outcomes, apply_eligibility, empty_outcomes  # noqa: E402
from e2r.runs.storage import save_tree  # noqa: E402

D, T = 22, 500
LAMBDA = 50


def synthetic(n: int, rng: np.random.Generator, success: float = 0.05, touch_len: int = 220) -> Outcomes:
    """Outcomes of ``n`` fake rollouts (descriptors in the claw scene's ranges)."""
    o = empty_outcomes(n, T)
    o.valid[:] = rng.random(n) < 0.9
    o.touched[:] = o.valid & (rng.random(n) < 0.3)
    o.success[:] = o.touched & (rng.random(n) < min(1.0, success / 0.3))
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
    o.b4[:] = rng.normal([0, 0.0, 0.3], 0.3, (n, 3))
    for q in (o.b3, o.b5):  # every descriptor of a success is defined
        v = rng.normal(size=(n, 4))
        q[:] = v / np.linalg.norm(v, axis=1, keepdims=True)
    o.ee_path[:] = np.nan
    for i in range(n):
        o.ee_path[i, : o.t_touch[i] + 1] = 0.0
    return apply_eligibility(o)


def add_in_chunks(algo, n_archive: int, n_success: int, rng: np.random.Generator) -> None:
    """Inject a novelty archive of ``n_archive`` rows and a success archive of ``n_success`` rows."""
    chunk = 20_000
    for a in range(0, n_archive, chunk):
        m = min(chunk, n_archive - a)
        algo._archive.append(algo.descriptors(synthetic(m, rng)))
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


def one_generation(algo, rng, success: float) -> float:
    """CPU seconds of one ask + tell (novelty, archive, selection), regeneration kept out."""
    algo._restarted_at = algo._generation + 1  # no regeneration in this ask
    t0 = time.process_time()
    g = algo.ask()
    t1 = time.process_time()
    out = synthetic(len(g), rng, success)
    t2 = time.process_time()
    algo.tell(g, out)
    return (t1 - t0) + (time.process_time() - t2)


def one_regeneration(algo) -> float:
    t0 = time.process_time()
    algo.regenerate()
    return time.process_time() - t0


def compare(algo, rng, gens: int, regens: int, success: float) -> dict:
    """Old and new path on ``algo``, alternating. Returns mean CPU seconds: ``gen_old``,
    ``gen_new`` (ask + tell), ``regen_old``, ``regen_new`` (after G_R generations of new
    successes), ``regen_cold`` (the new path's first regeneration: builds its kept state) and
    ``same_picks`` (both paths picked the same successes at every compared regeneration)."""
    algo.reference_knn = False
    one_generation(algo, rng, success)  # warm-up: builds the kept archive trees
    cold = one_regeneration(algo)
    gen = {True: [], False: []}
    for i in range(2 * gens):
        algo.reference_knn = bool(i % 2)
        gen[algo.reference_knn].append(one_generation(algo, rng, success))
    regen = {True: [], False: []}
    same = True
    for _ in range(regens):
        algo.reference_knn = False
        for _ in range(algo.g_r):
            one_generation(algo, rng, success)
        regen[False].append(one_regeneration(algo))
        picks = algo.last_regeneration.copy()
        algo.reference_knn = True
        regen[True].append(one_regeneration(algo))
        same &= np.array_equal(picks, algo.last_regeneration)
    algo.reference_knn = False
    return {"gen_old": float(np.mean(gen[True])), "gen_new": float(np.mean(gen[False])),
            "regen_old": float(np.mean(regen[True])), "regen_new": float(np.mean(regen[False])),
            "regen_cold": cold, "same_picks": bool(same)}


def other_algorithm(name: str, n_archive: int, gens: int) -> tuple[float, float]:
    """Mean CPU seconds of one generation of ``name`` (no success archive), old and new path
    alternating."""
    rng = np.random.default_rng(0)
    algo = ALGORITHMS[name](D, seed=0)
    g = algo.ask()
    algo.tell(g, synthetic(len(g), rng))
    add_in_chunks(algo, n_archive, 0, rng)
    one_generation(algo, rng, 0.05)  # warm-up: builds the kept trees
    t = {True: [], False: []}
    for i in range(2 * gens):
        algo.reference_knn = bool(i % 2)
        t[algo.reference_knn].append(one_generation(algo, rng, 0.05))
    return float(np.mean(t[True])), float(np.mean(t[False]))


def rollout_cpu_s(backend: str, n: int) -> float:
    """CPU seconds per kuka_claw + pb_mug rollout on ``backend`` (serial, world built first)."""
    from e2r.physics.task import make_task

    task = make_task("kuka_claw", "pb_mug") if backend == "pybullet" else make_task("kuka_claw", "pb_mug", sim=backend)
    g = np.random.default_rng(0).uniform(-1, 1, (n, task.genome_dim))
    task.evaluate(g[:1])  # build the world outside the timing
    t0 = time.process_time()
    task.evaluate(g)
    cpu = (time.process_time() - t0) / n
    task.close()
    return cpu


def available_backends() -> list[str]:
    try:
        from e2r.physics import BACKENDS
    except ImportError:  # e2r before the physics-backend interface: PyBullet only
        return ["pybullet"]
    return list(BACKENDS)


def peak_rss_mb() -> float:
    """This process's peak resident set (MB): VmHWM, which, unlike ``ru_maxrss``, does not carry
    the parent's peak over fork + exec."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # not Linux: the closest figure


def memory_child(n_archive: int, n_success: int, success: float, reference: bool) -> None:
    """(In a fresh process.) Build the state, run the new (or old) path, checkpoint; print JSON figures."""
    algo, rng = make_algo(n_archive, n_success)
    algo.reference_knn = reference
    rss_state = peak_rss_mb()
    for _ in range(2 * algo.g_r):
        one_generation(algo, rng, success)
    algo.regenerate()
    for _ in range(algo.g_r):
        one_generation(algo, rng, success)
    algo.regenerate()
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "checkpoint.npz"
        save_tree(path, algo.state_dict(), meta={})
        size = path.stat().st_size
    print(json.dumps({"peak_rss_state_mb": rss_state, "peak_rss_mb": peak_rss_mb(), "checkpoint_bytes": size}))


def peak_memory(n_archive: int, n_success: int, success: float, reference: bool) -> dict:
    out = subprocess.run([sys.executable, __file__, "--memory-child", str(n_archive), str(n_success), str(success),
                          "old" if reference else "new"], check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def share(t_algo: float, t_rollouts: float) -> float:
    return 100 * t_algo / (t_algo + t_rollouts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="*", default=[10_000, 100_000, 500_000],
                    help="archive sizes of the first table (none: skip it)")
    ap.add_argument("--gens", type=int, default=10, help="generations timed per path and size")
    ap.add_argument("--regens", type=int, default=2, help="regenerations timed per path and size")
    ap.add_argument("--rate-rollouts", type=int, default=20, help="rollouts timed for each backend's rate")
    ap.add_argument("--sim", nargs="+", default=None,
                    help="physics backends whose rollout rate is measured (default: every backend of this e2r)")
    ap.add_argument("--run-rollouts", type=int, default=400_000)
    ap.add_argument("--run-successes", type=int, nargs="*", default=[20_000, 100_000],
                    help="success-archive sizes assumed for the 400k-rollout run (none: skip that table)")
    ap.add_argument("--others", nargs="*", default=["nsmbs", "ns"],
                    help="other algorithms timed per generation at the run's novelty archive (none: skip)")
    ap.add_argument("--workers", type=int, default=2, help="rollout workers for the second share column")
    ap.add_argument("--quick", action="store_true", help="2 generations, 1 regeneration, 5 rollouts")
    ap.add_argument("--memory-child", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.memory_child:
        a = args.memory_child
        memory_child(int(a[0]), int(a[1]), float(a[2]), a[3] == "old")
        return
    if args.quick:
        args.gens, args.regens, args.rate_rollouts = 2, 1, 5
    backends = args.sim or available_backends()
    rates = {}
    for b in backends:
        try:
            rates[b] = rollout_cpu_s(b, args.rate_rollouts)
        except Exception as e:  # noqa: BLE001 - one line per backend that cannot run here
            if args.sim:
                sys.exit(f"overhead.py: backend {b!r} cannot run here ({type(e).__name__}: {e}); "
                         f"drop it from --sim or install it")
            print(f"backend {b}: not measured ({type(e).__name__}: {e})")
    fastest = min(rates, key=rates.get)
    t_roll = rates[fastest]
    w = args.workers
    for b, t in rates.items():
        print(f"rollout cost ({b}, kuka_claw + pb_mug, serial, measured now): {1e3 * t:.0f} ms CPU per rollout "
              f"({1 / t:.2f} rollouts per CPU s)")
    print(f"shares below at the fastest, {fastest}: {LAMBDA * t_roll:.2f} s of rollouts per generation of "
          f"{LAMBDA} on 1 core, {LAMBDA * t_roll / w:.2f} s on {w} workers\n")

    if args.sizes:
        print("| archive a | success archive a_s | ask+tell old / new (ms) | regeneration old / new (ms) | first new "
              f"regeneration (ms) | per gen incl. regen/G_R old / new (ms) | share, 1 core old / new | share, {w} "
              "workers old / new | same picks |")
        print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |")
        for n in args.sizes:
            algo, rng = make_algo(n, n)
            r = compare(algo, rng, args.gens, args.regens, 0.05)
            per_old = r["gen_old"] + r["regen_old"] / algo.g_r
            per_new = r["gen_new"] + r["regen_new"] / algo.g_r
            print(f"| {n:,} | {n:,} | {1e3 * r['gen_old']:.1f} / {1e3 * r['gen_new']:.1f} | {1e3 * r['regen_old']:.0f} / "
                  f"{1e3 * r['regen_new']:.1f} | {1e3 * r['regen_cold']:.0f} | {1e3 * per_old:.1f} / {1e3 * per_new:.1f} | "
                  f"{share(per_old, LAMBDA * t_roll):.2f} % / {share(per_new, LAMBDA * t_roll):.2f} % | "
                  f"{share(per_old, LAMBDA * t_roll / w):.2f} % / {share(per_new, LAMBDA * t_roll / w):.2f} % | "
                  f"{r['same_picks']} |", flush=True)
            del algo

    gens = (args.run_rollouts - 100) // LAMBDA
    n_archive = gens * 10
    if args.run_successes:
        print(f"\n{args.run_rollouts:,}-rollout run: {gens:,} generations -> novelty archive of {n_archive:,} rows "
              "(n_a = 10); offspring succeed at the run's mean rate")
        print(f"| successes | ask+tell old / new (ms) | regeneration old / new (ms) | per gen old / new (ms) | share, 1 core "
              f"old / new | share, {w} workers old / new | same picks | peak RSS old / new (MB) | checkpoint (MB) |")
        print("| ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: |")
        for s in args.run_successes:
            rate = s / args.run_rollouts
            algo, rng = make_algo(n_archive, s)
            r = compare(algo, rng, args.gens, args.regens, rate)
            del algo
            m_old, m = peak_memory(n_archive, s, rate, True), peak_memory(n_archive, s, rate, False)
            per_old = r["gen_old"] + r["regen_old"] / 10
            per_new = r["gen_new"] + r["regen_new"] / 10
            print(f"| {s:,} | {1e3 * r['gen_old']:.1f} / {1e3 * r['gen_new']:.1f} | {1e3 * r['regen_old']:.0f} / "
                  f"{1e3 * r['regen_new']:.1f} | {1e3 * per_old:.1f} / {1e3 * per_new:.1f} | "
                  f"{share(per_old, LAMBDA * t_roll):.2f} % / {share(per_new, LAMBDA * t_roll):.2f} % | "
                  f"{share(per_old, LAMBDA * t_roll / w):.2f} % / {share(per_new, LAMBDA * t_roll / w):.2f} % | "
                  f"{r['same_picks']} | {m_old['peak_rss_mb']:.0f} / {m['peak_rss_mb']:.0f} | {m['checkpoint_bytes'] / 1e6:.0f} |", flush=True)
    if args.others:
        print(f"\nOther algorithms at the run's novelty archive ({n_archive:,} rows), CPU per generation:")
        print("| algorithm | ask+tell old / new (ms) | share, 1 core old / new | "
              f"share, {w} workers old / new |")
        print("| --- | ---: | ---: | ---: |")
        for name in args.others:
            old, new = other_algorithm(name, n_archive, args.gens)
            print(f"| {name} | {1e3 * old:.1f} / {1e3 * new:.1f} | {share(old, LAMBDA * t_roll):.2f} % / "
                  f"{share(new, LAMBDA * t_roll):.2f} % | {share(old, LAMBDA * t_roll / w):.2f} % / "
                  f"{share(new, LAMBDA * t_roll / w):.2f} % |", flush=True)
    print(f"\nthis process's peak RSS: {peak_rss_mb():.0f} MB")


if __name__ == "__main__":
    main()
