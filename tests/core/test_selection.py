"""Selection (multiBCSel and friends), variation operators and the array stores."""

from __future__ import annotations

import numpy as np
import pytest

from e2r.core.archive import ArrayStore, SuccessArchive
from e2r.core.operators import explore_refine_sigmas, gaussian_mutation, uniform_genomes
from e2r.core.selection import (most_novel, multi_bc_select, multi_bc_tournament, refill,
                                sample_indices)
from e2r.outcome import apply_eligibility, empty_outcomes


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


# ---------------------------------------------------------------------------------- multiBCSel
def test_multi_bc_select_single_descriptor_is_truncation():
    nov = rng().random(50)
    nov[[3, 9]] = np.nan
    picked = multi_bc_select({"b1": nov}, 20, rng())
    assert np.array_equal(picked, most_novel(nov, 20))
    assert np.array_equal(picked, np.argsort(-np.nan_to_num(nov, nan=-1))[:20])


def test_multi_bc_select_no_duplicates_and_never_all_ineligible():
    g = rng(1)
    n = 300
    nov = {name: g.random(n) for name in ("b1", "b2", "b3", "b4", "b5")}
    dead = g.random(n) < 0.3  # ineligible on every descriptor (invalid rollouts)
    for name, v in nov.items():
        if name != "b1":  # b1: every valid rollout; the others: a random subset of them
            v[g.random(n) < 0.5] = np.nan
        v[dead] = np.nan
    picked = multi_bc_select(nov, 150, g)
    assert len(picked) == len(set(picked.tolist()))
    assert not dead[picked].any()
    # asking for more than the eligible candidates stops early
    picked_all = multi_bc_select(nov, n, g)
    assert set(picked_all.tolist()) == set(np.nonzero(~dead)[0].tolist())


def test_multi_bc_select_takes_most_novel_per_descriptor_and_splits_evenly():
    g = rng(2)
    n = 400
    a = np.full(n, np.nan)
    b = np.full(n, np.nan)
    on_a = g.random(n) < 0.5
    a[on_a] = g.random(on_a.sum())
    b[~on_a] = g.random((~on_a).sum())
    picked = multi_bc_select({"a": a, "b": b}, 100, g)
    from_a, from_b = picked[on_a[picked]], picked[~on_a[picked]]
    # each descriptor's picks are its most novel candidates, in order
    assert np.array_equal(from_a, most_novel(a, len(from_a)))
    assert np.array_equal(from_b, most_novel(b, len(from_b)))
    assert 35 <= len(from_a) <= 65  # uniform descriptor choice: about half each


def test_multi_bc_select_descriptor_choice_is_not_proportional():
    # 10 candidates on "rare", 290 on "common": the first 20 picks still split about evenly
    g = rng(3)
    rare = np.full(300, np.nan)
    rare[:10] = 1.0 + g.random(10)
    common = np.full(300, np.nan)
    common[10:] = g.random(290)
    nov = {"rare": rare, "common": common}
    counts = [np.sum(multi_bc_select(nov, 10, np.random.default_rng(s)) < 10) for s in range(200)]
    assert 4.0 < np.mean(counts) < 6.0


class ScriptedRng:
    """Stands in for the Generator: ``integers(n)`` returns the next scripted draw (checked < n)
    and records each ``n`` (the number of live descriptors at that pick)."""

    def __init__(self, draws):
        self.draws, self.asked = list(draws), []

    def integers(self, n):
        self.asked.append(n)
        d = self.draws.pop(0)
        assert 0 <= d < n
        return d


def test_multi_bc_select_skips_candidates_taken_on_another_descriptor():
    """a ranks rows 0, 1, 2 (novelty 3, 2, 1), b ranks 0, 2, 1 (3, 2, 1). Draws a, b, a:
    pick 1 on a is row 0, which is also b's head; pick 2 on b skips row 0 (taken on a) and takes
    row 2; pick 3 on a skips row 0 and takes row 1. Then only a row ineligible on a is left, on b
    only: c is eligible on row 0 alone and runs out as soon as a takes it."""
    a = np.array([3.0, 2.0, 1.0, np.nan])
    b = np.array([3.0, 1.0, 2.0, 0.5])
    r = ScriptedRng([0, 1, 0, 0])
    assert multi_bc_select({"a": a, "b": b}, 4, r).tolist() == [0, 2, 1, 3]
    assert r.asked == [2, 2, 2, 1]  # a has nothing left once 0, 1, 2 are taken: b alone is live
    c = np.array([5.0, np.nan, np.nan, np.nan])
    r = ScriptedRng([0, 0, 0])
    assert multi_bc_select({"a": a, "c": c}, 3, r).tolist() == [0, 1, 2]
    assert r.asked == [2, 1, 1]  # c's only candidate was taken on a: c drops out of the draw


class ScriptedTournamentRng(ScriptedRng):
    """Also scripts ``choice(n, size, replace)`` (the tournament entrants and the fill): returns the
    next scripted index list and records ``(n, size, replace)``."""

    def __init__(self, draws, choices):
        super().__init__(draws)
        self.choices, self.chosen = list(choices), []

    def choice(self, n, size, replace):
        self.chosen.append((n, size, replace))
        c = np.asarray(self.choices.pop(0))
        assert len(c) == size and (replace or len(set(c.tolist())) == size) and (c < n).all()
        return c


def test_multi_bc_tournament_by_hand():
    """qd_grasp's variant: 6 rows, a = [5, 1, -, 3, -, -], b = [-, 4, -, -, 6, -] (rows 2 and 5
    eligible on nothing), ratio 0.34: tournaments of int(0.34 * 6) = 2 distinct rows.
    T1 {0, 3}: only a is live (1 draw among 1), a's best is row 0 (5 > 3).
    T2 {1, 4}: a and b live, draw 1 = b: row 4 (6 > 4).
    T3 {2, 5}: nobody eligible: skipped, no descriptor drawn.
    T4 {0, 1}: draw 0 = a: row 0 again (put-back: it won T1 too), 5 > 1.
    One pick short: filled by a uniform sample of the whole pool, here row 2 (an ineligible row:
    qd_grasp's random.sample does not look), not a copy of a winner."""
    a = np.array([5.0, 1.0, np.nan, 3.0, np.nan, np.nan])
    b = np.array([np.nan, 4.0, np.nan, np.nan, 6.0, np.nan])
    r = ScriptedTournamentRng([0, 1, 0], [[0, 3], [1, 4], [2, 5], [0, 1], [2]])
    assert multi_bc_tournament({"a": a, "b": b}, 4, 0.34, r).tolist() == [0, 4, 0, 2]
    assert r.asked == [1, 2, 2]  # live descriptors per tournament (T3 drew none)
    assert r.chosen == [(6, 2, False)] * 4 + [(6, 1, False)]
    # ties go to the first entrant in draw order: rows 3 and 0 both 5 on a
    a2 = np.array([5.0, 1.0, np.nan, 5.0, np.nan, np.nan])
    r = ScriptedTournamentRng([0], [[3, 0]])
    assert multi_bc_tournament({"a": a2}, 1, 0.34, r).tolist() == [3]
    # a tournament size rounds down, at least 1 entrant; ratio 1.0 is the whole pool
    r = ScriptedTournamentRng([0], [[1]])
    assert multi_bc_tournament({"a": a}, 1, 0.1, r).tolist() == [1]


def test_multi_bc_tournament_statistics():
    """With a real generator: every tournament has int(0.15 * 150) = 22 entrants, so the pool's
    most novel row wins about 100 * 22 / 150 ~ 14.7 of 100 tournaments (put-back: many times), where
    the paper's multiBCSel takes each row at most once."""
    g = rng(9)
    nov = g.random(150)
    wins = [int(np.sum(multi_bc_tournament({"a": nov}, 100, 0.15, np.random.default_rng(s)) == np.argmax(nov)))
            for s in range(40)]
    assert 12.0 < np.mean(wins) < 17.5
    assert np.sum(multi_bc_select({"a": nov}, 100, g) == np.argmax(nov)) == 1


def test_multi_bc_select_deterministic_given_rng():
    nov = {"x": rng(4).random(80), "y": rng(5).random(80)}
    assert np.array_equal(multi_bc_select(nov, 40, rng(7)), multi_bc_select(nov, 40, rng(7)))


def test_refill_and_sample_indices():
    g = rng(6)
    out = refill(np.array([4, 2]), 6, 10, g)
    assert out[:2].tolist() == [4, 2] and set(out.tolist()) <= {2, 4} and len(out) == 6
    assert len(refill(np.zeros(0, np.int64), 5, 3, g)) == 5  # nothing selected: sample the pool
    s = sample_indices(10, 10, g)
    assert sorted(s.tolist()) == list(range(10))  # without replacement when possible
    assert len(sample_indices(3, 8, g)) == 8
    with pytest.raises(ValueError):
        sample_indices(0, 1, g)


# ---------------------------------------------------------------------------------- operators
def test_gaussian_mutation_clips_and_uses_per_gene_sigma():
    g = rng(8)
    x = np.zeros((20000, 4))
    y = gaussian_mutation(x, np.array([0.0, 0.01, 0.1, 5.0]), g)
    assert y.shape == x.shape and np.all(np.abs(y) <= 1.0)
    assert np.all(y[:, 0] == 0.0)
    np.testing.assert_allclose(y[:, 1:3].std(axis=0), [0.01, 0.1], rtol=0.05)
    assert np.mean(np.abs(y[:, 3]) == 1.0) > 0.8  # clipped, not wrapped
    z = gaussian_mutation(x, 0.1, g, indpb=0.3)
    assert 0.25 < np.mean(z != 0.0) < 0.35


def test_uniform_genomes_and_sigmas():
    u = uniform_genomes(1000, 7, rng(9))
    assert u.shape == (1000, 7) and u.min() >= -1 and u.max() <= 1 and u.std() > 0.5
    explore, refine = explore_refine_sigmas(10, 3, 0.2, 0.2, 0.02, 0.01)
    assert explore.tolist() == [0.2] * 3 + [0.01] * 7
    assert refine.tolist() == [0.02] * 3 + [0.2] * 7
    with pytest.raises(ValueError):
        explore_refine_sigmas(5, 2, 0.2, 0.2, 0.02, 0.01)


# ---------------------------------------------------------------------------------- stores
def test_array_store_growth_and_state():
    s = ArrayStore()
    for i in range(40):
        s.append({"x": np.full((3, 2), i, float), "i": np.full(3, i)})
    assert len(s) == 120 and s["x"].shape == (120, 2) and s["i"][-1] == 39
    with pytest.raises(ValueError):
        s["x"][0] = 1  # read-only views
    with pytest.raises(ValueError):
        s.append({"x": np.zeros((1, 2))})
    t = ArrayStore()
    t.load_state_dict(s.state_dict())
    assert np.array_equal(t["x"], s["x"]) and len(t) == 120


def test_success_archive():
    a = SuccessArchive(5)
    assert a.genomes.shape == (0, 5) and len(a.outcomes) == 0
    out = empty_outcomes(3, 4)
    out.valid[:] = out.touched[:] = out.success[:] = True
    out.b1[:] = 1.0
    apply_eligibility(out)
    a.add(np.zeros((3, 5)), out, np.array([7, 8, 9]), 2)
    a.add(np.ones((1, 5)), out[[1]], np.array([12]), 3)
    assert a.rollout_index.tolist() == [7, 8, 9, 12] and a.generation.tolist() == [2, 2, 2, 3]
    assert a.outcomes.b1.shape == (4, 3) and a.outcomes.ee_path.shape == (4, 4, 3)
    b = SuccessArchive(5)
    b.load_state_dict(a.state_dict())
    assert np.array_equal(b.genomes, a.genomes) and np.array_equal(b.outcomes.b1, a.outcomes.b1)


def _sorted_reference(v: np.ndarray, n: int) -> np.ndarray:
    """The contract of most_novel by a full stable sort (the implementation partitions first)."""
    ok = np.nonzero(~np.isnan(v))[0]
    return ok[np.argsort(-v[ok], kind="stable")][:max(n, 0)]


def test_most_novel_is_a_stable_descending_sort_with_ties_nan_and_inf():
    rng = np.random.default_rng(7)
    for _ in range(300):
        size = int(rng.integers(0, 60))
        v = rng.integers(0, 6, size).astype(float)  # many ties
        v[rng.random(size) < 0.2] = np.nan
        v[rng.random(size) < 0.05] = np.inf
        for n in (0, 1, 3, 10, 59, 100):
            got, want = most_novel(v, n), _sorted_reference(v, n)
            assert got.dtype == want.dtype and np.array_equal(got, want), (v, n)
