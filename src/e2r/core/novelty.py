"""Novelty: mean Euclidean distance to the k nearest neighbours in a reference set.

``rho(x) = (1/k') * sum_{i<=k'} ||b(x) - b(mu_i)||`` over the ``k' = min(k, n_others)`` nearest
*other* points of the reference set (paper Eq. 1, k = 15). When a query is itself a row of the
reference set, exactly that row (given by index) is left out, so duplicated descriptors still count
as neighbours at distance 0. A query with no other point in the reference set gets ``isolated``
(default ``inf``: "nothing around it", the most novel under max-selection).

Backends: scipy ``cKDTree`` for D <= 10, chunked numpy brute force above (``backend="auto"``).
:class:`GrowingKnn` and :func:`growing_novelty` give the k-d tree backend's results bit for bit
against a growing reference set (an archive) without rebuilding a tree over it at every query.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy.spatial import cKDTree

KDTREE_MAX_DIM = 10
"""``backend="auto"`` uses the k-d tree up to this descriptor dimension, brute force above."""

_BRUTE_CHUNK_ELEMENTS = 1 << 22  # distance-matrix entries per chunk (32 MiB of float64)

SelfIndex = None | bool | np.ndarray


def _self_index(self_index: SelfIndex, m: int, n: int) -> np.ndarray:
    """(m,) int64 index of each query's own row in the reference set, -1 when not in it."""
    if self_index is None or self_index is False:
        return np.full(m, -1, np.int64)
    if self_index is True:
        if m > n:
            raise ValueError(f"self_index=True needs the queries to be the first rows of the reference, got {m} > {n}")
        return np.arange(m, dtype=np.int64)
    idx = np.asarray(self_index, dtype=np.int64)
    if idx.shape != (m,):
        raise ValueError(f"self_index must have shape ({m},), got {idx.shape}")
    if np.any(idx >= n) or np.any(idx < -1):
        raise ValueError(f"self_index values must be in [-1, {n}), got range [{idx.min()}, {idx.max()}]")
    return idx


PARALLEL_QUERIES = 4096
"""Queries from which a k-d tree search runs on every core."""


def _knn_kdtree(queries: np.ndarray, reference: np.ndarray, kk: int) -> tuple[np.ndarray, np.ndarray]:
    # unbalanced trees build ~2x faster and give the same neighbours; big queries use every core
    # (the rollout workers are idle while the algorithm runs)
    tree = cKDTree(reference, balanced_tree=False, compact_nodes=False)
    dist, idx = tree.query(queries, k=kk, workers=-1 if len(queries) >= PARALLEL_QUERIES else 1)
    return dist.reshape(len(queries), kk), idx.reshape(len(queries), kk)


def _knn_brute(
    queries: np.ndarray, reference: np.ndarray, kk: int, self_idx: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """kk nearest neighbours by chunked matrix products; the self row is masked out by index, so
    only kk = k columns are needed (the caller then treats the self match as already dropped)."""
    m, n = len(queries), len(reference)
    r2 = np.einsum("ij,ij->i", reference, reference)
    dist = np.empty((m, kk))
    nn = np.empty((m, kk), np.int64)
    step = max(1, _BRUTE_CHUNK_ELEMENTS // max(n, 1))
    for s in range(0, m, step):
        q = queries[s : s + step]
        d2 = np.einsum("ij,ij->i", q, q)[:, None] - 2.0 * (q @ reference.T) + r2[None, :]
        rows = np.nonzero(self_idx[s : s + step] >= 0)[0]
        d2[rows, self_idx[s : s + step][rows]] = np.inf
        part = np.argpartition(d2, kk - 1, axis=1)[:, :kk] if kk < n else np.broadcast_to(np.arange(n), (len(q), n))
        # exact distances for the selected neighbours (the expansion above loses precision near 0)
        exact = np.linalg.norm(q[:, None, :] - reference[part], axis=-1)
        exact[np.take_along_axis(d2, part, axis=1) == np.inf] = np.inf
        order = np.argsort(exact, axis=1, kind="stable")
        dist[s : s + step] = np.take_along_axis(exact, order, axis=1)
        nn[s : s + step] = np.take_along_axis(part, order, axis=1)
    return dist, nn


def novelty(
    queries: np.ndarray,
    reference: np.ndarray,
    k: int = 15,
    self_index: SelfIndex = None,
    backend: str = "auto",
    isolated: float = np.inf,
) -> np.ndarray:
    """Novelty (m,) of ``queries`` (m, D) against ``reference`` (n, D), in descriptor units.

    ``self_index``: None/False (no query is in the reference), True (query i is reference row i),
    or an (m,) int array of reference rows (-1 = not in the reference). That row, and only it, is
    excluded. With fewer than ``k`` other points all of them are averaged; with none, ``isolated``.
    ``backend``: "auto" (k-d tree if D <= 10, else brute force), "kdtree" or "brute".
    """
    queries = np.asarray(queries, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    if queries.ndim != 2 or reference.ndim != 2 or queries.shape[1] != reference.shape[1]:
        raise ValueError(f"queries (m, D) and reference (n, D) must share D, got {queries.shape} and {reference.shape}")
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if not (np.isfinite(queries).all() and np.isfinite(reference).all()):
        raise ValueError("novelty() needs finite descriptors; drop ineligible (NaN) rows first or use multi_novelty()")
    m, n = len(queries), len(reference)
    self_idx = _self_index(self_index, m, n)
    out = np.full(m, float(isolated))
    if m == 0 or n == 0:
        return out
    if backend == "auto":
        backend = "kdtree" if queries.shape[1] <= KDTREE_MAX_DIM else "brute"
    if backend == "brute":
        kk = min(k, n)
        dist, _ = _knn_brute(queries, reference, kk, self_idx)
        keep = np.isfinite(dist)  # the masked self row shows up as inf when n <= k
    elif backend == "kdtree":
        kk = min(k + 1, n)
        dist, nn = _knn_kdtree(queries, reference, kk)
        keep = _kdtree_keep(nn, self_idx, k, kk)
    else:
        raise ValueError(f"backend must be 'auto', 'kdtree' or 'brute', got {backend!r}")
    _mean_kept(dist, keep, out)
    return out


def _kdtree_keep(nn: np.ndarray, self_idx: np.ndarray, k: int, kk: int) -> np.ndarray:
    """(m, kk) bool: the neighbour columns that count, given the kk nearest (self included) by
    index ``nn`` (m, kk) sorted by distance: the query's own row is dropped by index."""
    m = len(nn)
    has_self = self_idx >= 0
    keep = np.ones((m, kk), bool)
    is_self = nn == self_idx[:, None]
    found = is_self.any(axis=1)
    first_self = np.argmax(is_self, axis=1)
    rows = np.nonzero(has_self & found)[0]
    keep[rows, first_self[rows]] = False
    # self not among the kk returned: kk >= 1 points tie with it at distance 0, so dropping
    # the last column leaves k zero-distance others, exactly as excluding self would.
    keep[has_self & ~found, kk - 1] = False
    if kk > k:  # queries not in the reference only use the first k
        keep[~has_self, k:] = False
    return keep


def _mean_kept(dist: np.ndarray, keep: np.ndarray, out: np.ndarray) -> None:
    """``out[i]`` = mean of ``dist[i, keep[i]]`` where any column is kept (rows summed in one
    fixed order, so that the same (m, kk) distances give the same bits whatever m is)."""
    count = keep.sum(axis=1)
    total = np.where(keep, dist, 0.0).sum(axis=1)
    ok = count > 0
    out[ok] = total[ok] / count[ok]


REBUILD_ROWS = 2048
"""Rows a :class:`GrowingKnn` keeps in its small tree before it rebuilds its big tree over all rows."""


class GrowingKnn:
    """Exact k nearest neighbours in an append-only point set, without a k-d tree rebuilt over
    every point at each query.

    The points (n, D) float64 sit in two scipy cKDTrees: a big one over the first ``n_big`` rows,
    rebuilt over all rows only once more than ``rebuild_rows`` rows have been appended since, and
    a small one over the rest, rebuilt when rows arrive or when a query brings ``extra`` points
    (e.g. the current population). A query asks every tree for its kk nearest and merges them.
    A (query, point) distance comes from the same cKDTree routine whichever tree holds the point,
    so the merged kk distances are bit-identical to those of one tree over all points, and so is
    every novelty computed from them. Neighbours come ordered by (distance, index); where several
    points tie at the kk-th distance, which of them are returned is the trees' choice (as with
    one tree), and no distance depends on it.
    """

    def __init__(self, dim: int, rebuild_rows: int = REBUILD_ROWS) -> None:
        self.dim, self.rebuild_rows = int(dim), int(rebuild_rows)
        self._buf = np.empty((64, self.dim))
        self._n = 0
        self._big: cKDTree | None = None
        self._n_big = 0
        self._small: cKDTree | None = None  # over rows [n_big, n), no extra points; None: stale

    def __len__(self) -> int:
        return self._n

    @property
    def points(self) -> np.ndarray:
        """(n, D) the points, in insertion order (a read-only view)."""
        view = self._buf[: self._n]
        view.flags.writeable = False
        return view

    def extend(self, points: np.ndarray) -> None:
        """Append ``points`` (b, D), finite."""
        points = np.asarray(points, np.float64).reshape(-1, self.dim)
        if not len(points):
            return
        if self._n + len(points) > len(self._buf):
            grown = np.empty((max(2 * len(self._buf), self._n + len(points)), self.dim))
            grown[: self._n] = self._buf[: self._n]
            self._buf = grown
        self._buf[self._n : self._n + len(points)] = points
        self._n += len(points)
        self._small = None
        if self._n - self._n_big > self.rebuild_rows:
            self._big = _tree(self._buf[: self._n].copy())
            self._n_big = self._n

    def query(self, queries: np.ndarray, kk: int, extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The ``kk`` nearest of ``extra`` (e, D) + the points to each of ``queries`` (m, D):
        distances (m, kk) ascending and indices (m, kk) in that numbering (extra rows first, then
        ``e + row``). Needs ``kk <= e + n``."""
        queries = np.asarray(queries, np.float64).reshape(-1, self.dim)
        n_extra = 0 if extra is None else len(extra)
        if not 1 <= kk <= n_extra + self._n:
            raise ValueError(f"kk must be in [1, {n_extra + self._n}], got {kk}")
        workers = -1 if len(queries) >= PARALLEL_QUERIES else 1
        parts = []
        if self._n_big:
            d, i = self._big.query(queries, k=min(kk, self._n_big), workers=workers)
            parts.append((d, i + n_extra))
        recent = self._buf[self._n_big : self._n]
        if n_extra:
            small = _tree(np.concatenate([np.asarray(extra, np.float64), recent]))
        else:
            if self._small is None and len(recent):
                self._small = _tree(recent.copy())
            small = self._small
        if small is not None:
            d, i = small.query(queries, k=min(kk, small.n), workers=workers)
            i = i.reshape(len(queries), -1)
            i = np.where(i >= n_extra, i + self._n_big, i)  # recent rows come after the extra ones
            parts.append((d, i))
        m = len(queries)
        if len(parts) == 1:
            dist, idx = (np.ascontiguousarray(a.reshape(m, -1)) for a in parts[0])
            idx = idx.astype(np.int64, copy=False)
            rows = np.nonzero((dist[:, 1:] == dist[:, :-1]).any(axis=1))[0]  # ties: lower index first
            if len(rows):
                order = np.lexsort((idx[rows], dist[rows]), axis=1)
                idx[rows] = np.take_along_axis(idx[rows], order, axis=1)
            return dist, idx
        dist = np.concatenate([d.reshape(m, -1) for d, _ in parts], axis=1)
        idx = np.concatenate([i.reshape(m, -1) for _, i in parts], axis=1).astype(np.int64, copy=False)
        order = np.lexsort((idx, dist), axis=1)[:, :kk]
        return (np.ascontiguousarray(np.take_along_axis(dist, order, axis=1)),
                np.ascontiguousarray(np.take_along_axis(idx, order, axis=1)))


def _tree(points: np.ndarray) -> cKDTree:
    return cKDTree(points, balanced_tree=False, compact_nodes=False)


def growing_novelty(
    index: GrowingKnn,
    queries: np.ndarray,
    self_index: np.ndarray,
    k: int = 15,
    extra: np.ndarray | None = None,
    isolated: float = np.inf,
) -> np.ndarray:
    """Novelty (m,) of ``queries`` (m, D) against ``extra`` (e, D) + ``index``'s points, equal bit
    for bit to ``novelty(queries, reference, k, self_index, "kdtree", isolated)`` with
    ``reference = concatenate([extra, index.points])``. ``self_index`` (m,) int: each query's row
    in that reference (-1: not in it)."""
    queries = np.asarray(queries, np.float64).reshape(-1, index.dim)
    m, n = len(queries), (0 if extra is None else len(extra)) + len(index)
    self_idx = _self_index(np.asarray(self_index, np.int64), m, n)
    out = np.full(m, float(isolated))
    if m == 0 or n == 0:
        return out
    kk = min(k + 1, n)
    dist, nn = index.query(queries, kk, extra)
    _mean_kept(dist, _kdtree_keep(nn, self_idx, k, kk), out)
    return out


def eligible_rows(x: np.ndarray) -> np.ndarray:
    """(n,) bool: rows of ``x`` (n, D) that are all finite (NaN marks an ineligible descriptor)."""
    return np.isfinite(x).all(axis=1)


def multi_novelty(
    queries: Mapping[str, np.ndarray],
    reference: Mapping[str, np.ndarray],
    k: int = 15,
    self_index: SelfIndex = None,
    backend: str = "auto",
    isolated: float = np.inf,
) -> dict[str, np.ndarray]:
    """Per-descriptor novelty over the eligible (all-finite) rows only.

    ``queries[name]`` (m, D_name) and ``reference[name]`` (n, D_name) for every name in
    ``queries``; ``self_index`` as in :func:`novelty`, in reference-row numbering. For each name,
    the eligible queries are scored against the eligible reference rows. Returns name -> (m,)
    novelty, NaN where the query is ineligible.
    """
    result: dict[str, np.ndarray] = {}
    for name, q in queries.items():
        q = np.asarray(q, dtype=np.float64)
        r = np.asarray(reference[name], dtype=np.float64)
        m, n = len(q), len(r)
        self_idx = _self_index(self_index, m, n)
        qm, rm = eligible_rows(q), eligible_rows(r)
        compact = np.cumsum(rm) - 1  # reference row -> row among the eligible ones
        compact[~rm] = -1
        own = np.where(self_idx >= 0, compact[np.maximum(self_idx, 0)], -1)[qm] if n else np.full(qm.sum(), -1)
        out = np.full(m, np.nan)
        out[qm] = novelty(q[qm], r[rm], k, own, backend, isolated)
        result[name] = out
    return result
