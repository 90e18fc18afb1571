"""The kept k-d trees and the incremental E2R regeneration give the same bits as the e2r 0.1
code path (``reference_knn = True``: one tree rebuilt over population + archive at every
generation, all-against-all novelty at every regeneration), kept in the code as the reference."""

from __future__ import annotations

import numpy as np
import pytest

from e2r.algorithms import E2R, NS, NSMBS, RandomSearch
from e2r.outcome import apply_eligibility, canonical_quaternion, empty_outcomes

from test_algorithms import json_npz_roundtrip, toy_outcomes

DIM = 10
CLASSES = [RandomSearch, NS, NSMBS, E2R]


def flat(state: dict, prefix: str = ""):
    for key, value in sorted(state.items()):
        if isinstance(value, dict):
            yield from flat(value, prefix + key + "/")
        else:
            yield prefix + key, value


def assert_same_state(a: dict, b: dict) -> None:
    """Every array equal bit for bit (dtype, shape, bytes; NaN included), every scalar equal."""
    fa, fb = dict(flat(a)), dict(flat(b))
    assert fa.keys() == fb.keys()
    for key, x in fa.items():
        y = fb[key]
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), key
        else:
            assert x == y, key


def grid_outcomes(genomes: np.ndarray):
    """Toy outcomes on a coarse grid: many equal descriptors and equal novelties (ties), and
    duplicates whenever mutation lands in the same cell."""
    g = np.round(np.asarray(genomes) * 2) / 2
    return toy_outcomes(g)


def run_both(cls, steps: int, outcomes=toy_outcomes, succeed_after: int = 0, **kw):
    """The same run on the incremental and on the reference path; returns both algorithms and
    both per-step infos."""
    algos, infos = [], []
    for reference in (False, True):
        algo = cls(DIM, **{"seed": 5, "mu": 12, "lambda_": 8, **kw})
        algo.reference_knn = reference
        log = []
        for _ in range(steps):
            x = algo.ask()
            out = outcomes(x) if algo.n_evaluated >= succeed_after else toy_outcomes(x, succeed=False)
            log.append(algo.tell(x, out))
        algos.append(algo)
        infos.append(log)
    return algos, infos


def assert_same_infos(a: list, b: list) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.keys() == y.keys()
        for key in x:
            if key == "novelty":
                assert x[key].keys() == y[key].keys()
                for name in x[key]:
                    assert x[key][name].tobytes() == y[key][name].tobytes(), name
            else:
                assert np.array_equal(x[key], y[key]), key


@pytest.mark.parametrize("cls", CLASSES)
@pytest.mark.parametrize("outcomes", [toy_outcomes, grid_outcomes])
def test_full_runs_identical_to_reference_path(cls, outcomes):
    kw = {"g_r": 2} if cls is E2R else {}
    (new, ref), (info_new, info_ref) = run_both(cls, 90, outcomes, **kw)
    assert_same_infos(info_new, info_ref)
    assert_same_state(new.state_dict(), ref.state_dict())
    assert len(new.successes) > (0 if cls is RandomSearch else 50)
    if cls is E2R:
        assert new.n_regenerations > 30


def test_e2r_restarts_and_kdtree_backend_identical_to_reference_path():
    """Impatience restarts clear the archive (the kept trees must follow); explicit k-d tree
    backend; regenerations with few successes (fewer than k: every value recomputed)."""
    (new, ref), (info_new, info_ref) = run_both(E2R, 70, grid_outcomes, succeed_after=150, g_i=4, g_r=2,
                                                knn_backend="kdtree", mu=16, lambda_=6)
    assert new.n_restarts >= 2 and new.n_regenerations > 10
    assert_same_infos(info_new, info_ref)
    assert_same_state(new.state_dict(), ref.state_dict())


@pytest.mark.parametrize("cls, backend", [(NSMBS, "auto"), (E2R, "auto"), (NS, "kdtree")])
def test_incremental_path_agrees_with_brute_force(cls, backend):
    """The kept k-d trees (``GrowingKnn``, the incremental path) against the brute-force backend,
    which never keeps a tree: the same novelty up to rounding (the two compute distances by
    different routines), hence the same survivors, archive additions, successes and population.
    NSMBS's and E2R's descriptors (3 or 4 dims) are within ``KDTREE_MAX_DIM``, so ``"auto"`` takes
    the incremental path; NS's one descriptor (17 dims) is above it and needs ``"kdtree"``."""
    from e2r.core.novelty import KDTREE_MAX_DIM
    from e2r.outcome import DESCRIPTORS

    dims = [17] if cls is NS else [DESCRIPTORS[n] for n in cls.descriptor_names]
    assert all(d <= KDTREE_MAX_DIM for d in dims) == (backend == "auto")
    algos, logs = [], []
    for knn in (backend, "brute"):
        algo = cls(DIM, seed=5, mu=12, lambda_=8, knn_backend=knn)
        algos.append(algo)
        log: list[dict] = []
        logs.append(log)
        for _ in range(40):
            x = algo.ask()
            log.append(algo.tell(x, toy_outcomes(x)))
    inc, brute = algos
    # the incremental path was taken (it keeps one tree set per descriptor), brute force kept none
    assert sorted(inc._archive_knn) == sorted(inc.descriptor_names) and brute._archive_knn == {}
    assert all(inc._incremental_knn(d) and not brute._incremental_knn(d) for d in dims)
    for a, b in zip(*logs):
        for name in a["novelty"]:
            np.testing.assert_allclose(a["novelty"][name], b["novelty"][name], rtol=1e-12, atol=1e-12)
        for key in ("survived", "archived", "success"):
            assert np.array_equal(a[key], b[key]), key
    assert np.array_equal(inc.population, brute.population)
    assert np.array_equal(inc.successes.genomes, brute.successes.genomes) and len(inc.successes) > 40
    for name in inc.descriptor_names:
        assert np.array_equal(inc.archive[name], brute.archive[name], equal_nan=True)


def success_outcomes(n: int, rng: np.random.Generator, grid: bool):
    """n successful toy rollouts with random descriptors (on a coarse grid if ``grid``)."""
    g = rng.uniform(-1, 1, (n, DIM))
    if grid:
        g = np.round(g * 2) / 2
    out = empty_outcomes(n, 4)
    out.valid[:] = out.touched[:] = out.success[:] = True
    out.t_touch[:] = 2
    out.b1[:], out.b2[:] = g[:, 0:3], g[:, 3:6]
    out.b3[:] = canonical_quaternion(np.c_[g[:, 6:9], np.full(n, 2.0)])
    out.b4[:] = g[:, 0:3] + g[:, 9:10]
    out.b5[:] = canonical_quaternion(np.c_[g[:, 3:6], np.full(n, 1.5)])
    out.ee_path[:] = g[:, None, :3]
    return np.clip(g, -1, 1), apply_eligibility(out)


@pytest.mark.parametrize("grid", [False, True])
def test_regeneration_picks_on_a_growing_success_archive(grid):
    """The same archive sequence through both paths: after each batch of new successes (from 1
    row to past k, then hundreds, then a duplicate batch) the picks and their order are equal."""
    rng = np.random.default_rng(11)
    algos = []
    for reference in (False, True):
        algo = E2R(DIM, seed=0, mu=40, lambda_=8)
        algo.reference_knn = reference
        algos.append(algo)
    sizes = [1, 1, 3, 9, 2, 1, 30, 200, 5, 0, 400, 1]
    for step, n in enumerate(sizes):
        g, out = success_outcomes(n, rng, grid)
        if step == len(sizes) - 2:  # exact copies of earlier successes
            rows = rng.integers(0, len(algos[0].successes), n)
            g, out = algos[0].successes.genomes[rows], algos[0].successes.rows(rows)
        for algo in algos:
            algo.successes.add(g, out, np.arange(n), step)
        new, ref = (a.regeneration_indices() for a in algos)
        assert new.dtype == ref.dtype and np.array_equal(new, ref), step
    assert len(new) == 40


def test_regeneration_with_ineligible_successes():
    """Successes whose b4 or b5 are NaN (e.g. other eligibility conventions) are never picked
    on that group, on either path."""
    rng = np.random.default_rng(3)
    algos = [E2R(DIM, seed=0, mu=20, lambda_=8), E2R(DIM, seed=0, mu=20, lambda_=8)]
    algos[1].reference_knn = True
    for step in range(6):
        g, out = success_outcomes(40, rng, grid=True)
        out.b5[rng.random(40) < 0.3] = np.nan
        out.b2[rng.random(40) < 0.3] = np.nan
        for algo in algos:
            algo.successes.add(g, out, np.arange(40), step)
        new, ref = (a.regeneration_indices() for a in algos)
        assert np.array_equal(new, ref), step


@pytest.mark.parametrize("cls", [NS, NSMBS, E2R])
@pytest.mark.parametrize("stop", [1, 2, 23, 40])
@pytest.mark.parametrize("pending", [False, True])
def test_resume_with_kept_trees_is_bit_identical(cls, stop, pending):
    """Checkpoint after ``stop`` ask/tell rounds (1: generation 0 just told), or between the next
    ask and its tell, load into a fresh object (its kept trees and success novelty rebuilt from
    the archives) and go on: the same state as the run that never stopped, on the incremental
    path."""
    kw = {"seed": 9, "mu": 12, "lambda_": 8, **({"g_r": 3} if cls is E2R else {})}
    whole = cls(DIM, **kw)
    part = cls(DIM, **kw)
    for step in range(60):
        for algo in (whole, part) if step < stop else (whole,):
            x = algo.ask()
            algo.tell(x, grid_outcomes(x))
    if pending:
        part.ask()
    resumed = cls(DIM, **kw)
    resumed.load_state_dict(json_npz_roundtrip(part.state_dict()))
    if pending:
        x = resumed.pending_genomes
        resumed.tell(x, grid_outcomes(x))
    for _ in range(60 - stop - pending):
        x = resumed.ask()
        resumed.tell(x, grid_outcomes(x))
    assert_same_state(resumed.state_dict(), whole.state_dict())


def test_regeneration_picks_while_the_archive_grows_past_k():
    """Below k + 1 eligible successes a novelty is a mean over fewer neighbours and may *grow*
    when points arrive, so old values are no bounds there: many small archives, small k, both
    paths pick the same."""
    rng = np.random.default_rng(2)
    for trial in range(60):
        algos = [E2R(DIM, seed=0, mu=4, lambda_=8, k=3), E2R(DIM, seed=0, mu=4, lambda_=8, k=3)]
        algos[1].reference_knn = True
        for step in range(6):
            n = int(rng.integers(1, 4))
            g, out = success_outcomes(n, rng, grid=trial % 2 == 0)
            out.b4[:] *= rng.uniform(0.1, 3.0)  # clusters of different spreads
            for algo in algos:
                algo.successes.add(g, out, np.arange(n), step)
            new, ref = (a.regeneration_indices() for a in algos)
            assert np.array_equal(new, ref), (trial, step)


def test_real_physics_e2r_run_identical_to_reference_path(claw_task, claw_genomes):
    """A short E2R run on PyBullet (kuka_claw + pb_mug): its initial population holds 4 stored
    grasps so that refine/explore offspring succeed and regenerations happen. The reference path
    reuses the outcomes of genomes already rolled out (a rollout is deterministic) and rolls out
    any other: both runs end in the same state."""
    seen: dict[bytes, object] = {}

    def evaluate(genomes: np.ndarray):
        fresh = [i for i, g in enumerate(genomes) if g.tobytes() not in seen]
        if fresh:
            out = claw_task.evaluate(genomes[fresh])
            for j, i in enumerate(fresh):
                seen[genomes[i].tobytes()] = out[j]
        from e2r.outcome import Outcomes

        return Outcomes.concatenate([seen[g.tobytes()] for g in genomes])

    states, n_rollouts = [], []
    for reference in (False, True):
        algo = E2R(claw_task.genome_dim, seed=1, mu=8, lambda_=4, g_r=2)
        algo.reference_knn = reference
        algo.set_initial_genomes(claw_genomes["success"][:4])  # known grasps in generation 0
        for _ in range(6):
            x = algo.ask()
            algo.tell(x, evaluate(x))
        states.append(algo.state_dict())
        n_rollouts.append(len(seen))
        assert algo.n_regenerations >= 2 and len(algo.successes) >= 4
    assert n_rollouts[1] == n_rollouts[0]  # the reference run asked for no other genome
    assert_same_state(*states)


def test_regeneration_follows_a_replaced_success_archive():
    """Successes cleared and re-added (a different archive of a larger size): the kept novelty
    is rebuilt, not extended."""
    rng = np.random.default_rng(4)
    algos = [E2R(DIM, seed=0, mu=20, lambda_=8), E2R(DIM, seed=0, mu=20, lambda_=8)]
    algos[1].reference_knn = True
    for n in (60, 90):
        g, out = success_outcomes(n, rng, grid=False)
        for algo in algos:
            algo.successes.clear()
            algo.successes.add(g, out, np.arange(n), 1)
        new, ref = (a.regeneration_indices() for a in algos)
        assert np.array_equal(new, ref)


@pytest.mark.parametrize("reference", [False, True])
def test_regeneration_without_eligible_successes_warns_and_takes_the_first_rows(reference, caplog):
    """Successes with no eligible b2..b5 (inconsistent outcomes) cannot be ranked: the population
    is the first min(n_s, 2 n_R) = 2 * (5 // 2) = 4 of the 5 successes, said in one warning line;
    a regeneration that can rank them says nothing."""
    import logging

    algo = E2R(DIM, seed=0, mu=20, lambda_=8)
    algo.reference_knn = reference
    g, out = success_outcomes(5, np.random.default_rng(1), grid=False)
    for name in ("b2", "b3", "b4", "b5"):
        getattr(out, name)[:] = np.nan
    algo.successes.add(g, out, np.arange(5), 0)
    with caplog.at_level(logging.WARNING, logger="e2r.algorithms.e2r"):
        assert algo.regeneration_indices().tolist() == [0, 1, 2, 3]
    (rec,) = caplog.records
    msg = rec.getMessage()
    assert rec.levelno == logging.WARNING and "\n" not in msg
    assert "none of the 5 successes has eligible approach" in msg and "the first 4 successes" in msg
    caplog.clear()
    ok = E2R(DIM, seed=0, mu=20, lambda_=8)
    ok.reference_knn = reference
    ok.successes.add(*success_outcomes(5, np.random.default_rng(1), grid=False), np.arange(5), 0)
    with caplog.at_level(logging.WARNING, logger="e2r.algorithms.e2r"):
        assert len(ok.regeneration_indices()) == 4
    assert not caplog.records
