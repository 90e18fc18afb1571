"""Novelty (k-NN mean distance) against a brute-force reference, for both backends."""

from __future__ import annotations

import numpy as np
import pytest

import e2r.core.novelty as nov_mod
from e2r.core.novelty import multi_novelty, novelty

BACKENDS = ["kdtree", "brute", "auto"]


def reference_novelty(queries, reference, k, self_idx=None, isolated=np.inf):
    """Straightforward definition: drop the query's own row by index, average the k smallest."""
    m = len(queries)
    self_idx = np.full(m, -1) if self_idx is None else np.asarray(self_idx)
    out = np.empty(m)
    for i in range(m):
        d = np.linalg.norm(reference - queries[i], axis=1)
        if self_idx[i] >= 0:
            d = np.delete(d, self_idx[i])
        out[i] = np.sort(d)[:k].mean() if len(d) else isolated
    return out


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("dim", [3, 4, 16])
def test_matches_reference_self_in_reference(backend, dim, rng):
    ref = rng.normal(size=(200, dim))
    got = novelty(ref[:60], ref, k=15, self_index=True, backend=backend)
    np.testing.assert_allclose(got, reference_novelty(ref[:60], ref, 15, np.arange(60)), rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("dim", [3, 16])
def test_matches_reference_external_queries(backend, dim, rng):
    ref = rng.normal(size=(100, dim))
    q = rng.normal(size=(30, dim))
    np.testing.assert_allclose(novelty(q, ref, 15, None, backend), reference_novelty(q, ref, 15), rtol=1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
def test_mixed_self_index(backend, rng):
    ref = rng.normal(size=(50, 5))
    q = np.concatenate([ref[[7, 3, 40]], rng.normal(size=(2, 5))])
    idx = np.array([7, 3, 40, -1, -1])
    np.testing.assert_allclose(novelty(q, ref, 15, idx, backend), reference_novelty(q, ref, 15, idx), rtol=1e-10)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n", [1, 2, 5, 15, 16])
def test_fewer_than_k_points(backend, n, rng):
    ref = rng.normal(size=(n, 3))
    got = novelty(ref, ref, k=15, self_index=True, backend=backend)
    np.testing.assert_allclose(got, reference_novelty(ref, ref, 15, np.arange(n)), rtol=1e-10)
    if n == 1:
        assert got[0] == np.inf  # no other point: isolated
    assert novelty(ref[:1], ref, 15, True, backend, isolated=0.0)[0] == (0.0 if n == 1 else got[0])


@pytest.mark.parametrize("backend", BACKENDS)
def test_duplicates_count_as_neighbours(backend, rng):
    base = rng.normal(size=(6, 3))
    ref = np.concatenate([np.repeat(base[:1], 20, axis=0), base[1:], np.repeat(base[2:3], 3, axis=0)])
    rng.shuffle(ref)
    got = novelty(ref, ref, k=15, self_index=True, backend=backend)
    np.testing.assert_allclose(got, reference_novelty(ref, ref, 15, np.arange(len(ref))), rtol=1e-10, atol=1e-12)
    # a point with exactly one duplicate: the duplicate is a neighbour at distance 0
    pair = np.array([[0.0, 0, 0], [0.0, 0, 0], [1.0, 0, 0]])
    np.testing.assert_allclose(novelty(pair, pair, 2, True, backend), [0.5, 0.5, 1.0])


def test_brute_chunking(monkeypatch, rng):
    monkeypatch.setattr(nov_mod, "_BRUTE_CHUNK_ELEMENTS", 64)
    ref = rng.normal(size=(40, 12))
    got = novelty(ref, ref, 15, True, "brute")
    np.testing.assert_allclose(got, reference_novelty(ref, ref, 15, np.arange(40)), rtol=1e-10)


def test_empty_and_errors(rng):
    assert novelty(np.zeros((0, 3)), rng.normal(size=(4, 3))).shape == (0,)
    assert np.all(novelty(np.ones((2, 3)), np.zeros((0, 3))) == np.inf)
    with pytest.raises(ValueError, match="share D"):
        novelty(np.ones((2, 3)), np.ones((2, 4)))
    with pytest.raises(ValueError, match="finite"):
        novelty(np.full((2, 3), np.nan), np.ones((2, 3)))
    with pytest.raises(ValueError, match="backend"):
        novelty(np.ones((2, 3)), np.ones((2, 3)), backend="faiss")
    with pytest.raises(ValueError, match="self_index"):
        novelty(np.ones((2, 3)), np.ones((2, 3)), self_index=np.array([0]))


@pytest.mark.parametrize("backend", BACKENDS)
def test_multi_novelty_uses_eligible_rows_only(backend, rng):
    n_pool, n_arch = 40, 25
    ref = {"a": rng.normal(size=(n_pool + n_arch, 3)), "b": rng.normal(size=(n_pool + n_arch, 14))}
    ref["a"][rng.random(n_pool + n_arch) < 0.4] = np.nan
    ref["b"][rng.random(n_pool + n_arch) < 0.8] = np.nan  # few eligible: fewer than k
    pool = {name: r[:n_pool] for name, r in ref.items()}
    got = multi_novelty(pool, ref, k=15, self_index=True, backend=backend)
    for name, r in ref.items():
        ok = np.isfinite(r).all(axis=1)
        compact = np.cumsum(ok) - 1
        q_ok = ok[:n_pool]
        expect = np.full(n_pool, np.nan)
        expect[q_ok] = reference_novelty(r[:n_pool][q_ok], r[ok], 15, compact[:n_pool][q_ok])
        np.testing.assert_allclose(got[name], expect, rtol=1e-10)
        assert np.array_equal(np.isnan(got[name]), ~q_ok)


def test_multi_novelty_single_eligible_is_isolated():
    x = np.full((4, 3), np.nan)
    x[2] = 1.0
    got = multi_novelty({"b": x}, {"b": x}, 15, True)["b"]
    assert np.isnan(got[[0, 1, 3]]).all() and got[2] == np.inf


# ---------------------------------------------------------------- kept trees over a growing set
from e2r.core.novelty import GrowingKnn, growing_novelty  # noqa: E402


def grid_points(rng, n, dim, dup_from=None):
    """Points on an integer grid (exact squared distances, so many exact ties), some of them
    copies of earlier rows (duplicates)."""
    p = rng.integers(-3, 4, size=(n, dim)).astype(np.float64)
    if dup_from is not None and len(dup_from) and n:
        take = rng.random(n) < 0.3
        p[take] = dup_from[rng.integers(0, len(dup_from), int(take.sum()))]
    return p


def brute_knn(queries, reference, kk):
    """kk nearest by exact squared distance (integer grid), ties to the lower index: (m, kk)
    distances and indices."""
    d2 = ((queries[:, None, :] - reference[None, :, :]) ** 2).sum(axis=-1)
    idx = np.broadcast_to(np.arange(len(reference)), d2.shape)
    order = np.lexsort((idx, d2), axis=1)[:, :kk]
    return np.sqrt(np.take_along_axis(d2, order, axis=1)), order


@pytest.mark.parametrize("dim", [3, 4])
@pytest.mark.parametrize("rebuild_rows", [1, 7, 64])
def test_growing_knn_same_neighbours_as_brute_force_with_ties_and_duplicates(dim, rebuild_rows, rng):
    index = GrowingKnn(dim, rebuild_rows=rebuild_rows)
    points = np.zeros((0, dim))
    for step in range(12):
        new = grid_points(rng, int(rng.integers(0, 25)), dim, points)
        index.extend(new)
        points = np.concatenate([points, new])
        extra = grid_points(rng, int(rng.integers(0, 10)), dim, points)
        ref = np.concatenate([extra, points])
        if not len(ref):
            continue
        queries = np.concatenate([ref[rng.integers(0, len(ref), 6)], grid_points(rng, 3, dim)])
        kk = int(rng.integers(1, min(20, len(ref)) + 1))
        dist, idx = index.query(queries, kk, extra if len(extra) else None)
        want_d, want_i = brute_knn(queries, ref, kk)
        assert dist.tobytes() == want_d.tobytes(), step
        d_all = np.sqrt(((queries[:, None, :] - ref[None, :, :]) ** 2).sum(axis=-1))
        for row in range(len(queries)):
            last = want_d[row, -1]
            inner = idx[row][dist[row] < last]
            assert np.array_equal(inner, want_i[row][want_d[row] < last])  # same neighbours, same order
            # at the k-th distance any of the tied points is a neighbour (ties to the lower index
            # within what the trees return); none is repeated, and each really is at that distance
            tied = idx[row][dist[row] == last]
            assert len(set(tied)) == len(tied) and np.all(d_all[row, tied] == last)
            assert np.all(np.diff(tied) > 0)
        # and bit for bit the distances of one k-d tree over everything
        tree_d, _ = nov_mod._knn_kdtree(queries, ref, kk)
        assert dist.tobytes() == tree_d.tobytes()
    assert index.points.shape == points.shape and np.array_equal(index.points, points)


@pytest.mark.parametrize("dim", [3, 4])
@pytest.mark.parametrize("grid", [True, False])
def test_growing_novelty_bit_identical_to_novelty(dim, grid, rng):
    """Against today's k-d tree novelty (one tree over everything) on a growing set: self rows
    excluded by index, duplicates, fewer than k points, external queries."""
    index = GrowingKnn(dim, rebuild_rows=16)
    points = np.zeros((0, dim))
    for step in range(25):
        n_new = int(rng.integers(0, 12))
        new = grid_points(rng, n_new, dim, points) if grid else rng.normal(size=(n_new, dim))
        index.extend(new)
        points = np.concatenate([points, new])
        extra = grid_points(rng, int(rng.integers(0, 8)), dim, points)
        ref = np.concatenate([extra, points])
        for k in (1, 4, 15):
            own = np.concatenate([np.arange(len(extra)), len(extra) + rng.integers(0, len(points), 4)]) \
                if len(points) else np.arange(len(extra))
            got = growing_novelty(index, ref[own], own, k, extra if len(extra) else None)
            want = novelty(ref[own], ref, k, own, "kdtree")
            assert got.tobytes() == want.tobytes(), (step, k)
            np.testing.assert_allclose(got, reference_novelty(ref[own], ref, k, own), rtol=1e-12, atol=1e-12)
            outside = grid_points(rng, 3, dim)
            got = growing_novelty(index, outside, np.full(3, -1), k, extra if len(extra) else None)
            assert got.tobytes() == novelty(outside, ref, k, None, "kdtree").tobytes()


def test_growing_knn_rows_of_one_query_do_not_depend_on_the_batch(rng):
    """A success's novelty is recomputed alone or with others: the bits must not change."""
    index = GrowingKnn(4, rebuild_rows=50)
    index.extend(rng.normal(size=(300, 4)))
    index.extend(rng.normal(size=(30, 4)))
    all_rows = np.arange(len(index))
    together = growing_novelty(index, index.points, all_rows, 15)
    alone = np.concatenate([growing_novelty(index, index.points[i : i + 1], all_rows[i : i + 1], 15)
                            for i in range(0, len(index), 37)])
    assert alone.tobytes() == together[::37].tobytes()


def test_growing_knn_errors_and_empty(rng):
    index = GrowingKnn(3)
    assert len(index) == 0 and growing_novelty(index, np.zeros((2, 3)), np.full(2, -1)).tolist() == [np.inf] * 2
    with pytest.raises(ValueError, match="kk"):
        index.query(np.zeros((1, 3)), 1)
    index.extend(np.zeros((0, 3)))
    index.extend(np.ones((1, 3)))
    assert growing_novelty(index, np.ones((1, 3)), np.array([0]))[0] == np.inf  # alone: isolated
