"""Selection operators over index sets. Every function takes an explicit ``numpy.random.Generator``.

Novelty arrays use NaN for "descriptor ineligible for this individual" (see
:func:`e2r.core.novelty.multi_novelty`); such entries are never chosen on that descriptor.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def sample_indices(n_pool: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) indices drawn uniformly from ``range(n_pool)``: without replacement when
    ``n <= n_pool``, with replacement otherwise (e.g. a regenerated population smaller than lambda)."""
    if n_pool < 1:
        raise ValueError("cannot sample from an empty pool")
    return rng.choice(n_pool, size=n, replace=n > n_pool).astype(np.int64)


def refill(selected: np.ndarray, n: int, n_pool: int, rng: np.random.Generator) -> np.ndarray:
    """Pad ``selected`` up to ``n`` indices with copies of uniformly drawn selected members
    (GB's ``REFILL_POP = 'copies'``). If nothing was selected, fall back to a uniform sample of the
    whole pool (:func:`sample_indices`) so that the population never becomes empty."""
    selected = np.asarray(selected, dtype=np.int64)
    if len(selected) >= n:
        return selected[:n]
    if len(selected) == 0:
        return sample_indices(n_pool, n, rng)
    extra = selected[rng.integers(len(selected), size=n - len(selected))]
    return np.concatenate([selected, extra])


def most_novel(novelty: np.ndarray, n: int) -> np.ndarray:
    """Indices of the (at most) ``n`` highest novelties, descending; NaN never selected; ties go to
    the lower index. O(N + c log c): a partition finds the n-th highest value and only the c
    candidates at or above it are sorted (the same indices and order as a full stable sort)."""
    novelty = np.asarray(novelty, dtype=np.float64)
    ok = np.nonzero(~np.isnan(novelty))[0]
    if n <= 0:
        return ok[:0]
    if len(ok) > n:
        values = novelty[ok]
        nth = np.partition(values, len(values) - n)[len(values) - n]  # the n-th highest
        ok = ok[values >= nth]  # ascending index, ties at the n-th value included
    return ok[np.argsort(-novelty[ok], kind="stable")][:n]


def multi_bc_select(novelty: Mapping[str, np.ndarray], n: int, rng: np.random.Generator) -> np.ndarray:
    """NSMBS's ``multiBCSel`` (GB ``select_n_multi_bd_tournsize``, ``tournsize='max'``).

    ``novelty``: descriptor name -> (N,) novelty of the pool, NaN where ineligible. Picks up to
    ``n`` distinct pool indices one at a time: each pick draws a descriptor uniformly among those
    that still have an eligible remaining candidate, then takes that descriptor's most novel
    remaining candidate. Stops early when no remaining candidate has any eligible descriptor, so the
    result may be shorter than ``n`` (see :func:`refill`); all-ineligible individuals are never
    picked. Returns (<= n,) int64 indices in pick order.
    """
    names = list(novelty)
    if not names:
        return np.zeros(0, np.int64)
    size = len(novelty[names[0]])
    orders = [most_novel(novelty[name], size) for name in names]
    heads = [0] * len(names)
    taken = np.zeros(size, bool)
    picks: list[int] = []
    while len(picks) < n:
        live = []
        for j, order in enumerate(orders):  # advance past candidates taken on other descriptors
            while heads[j] < len(order) and taken[order[heads[j]]]:
                heads[j] += 1
            if heads[j] < len(order):
                live.append(j)
        if not live:
            break
        j = live[int(rng.integers(len(live)))]
        i = int(orders[j][heads[j]])
        taken[i] = True
        picks.append(i)
    return np.asarray(picks, dtype=np.int64)


def multi_bc_tournament(novelty: Mapping[str, np.ndarray], n: int, ratio: float, rng: np.random.Generator) -> np.ndarray:
    """qd_grasp's multiBCSel (``utils/evo_tools.py:select_n_multi_bd_tournsize`` with a
    ``tournsize_ratio`` and ``putback=True``): the authors' variant of :func:`multi_bc_select`.

    ``n`` tournaments, each of ``max(1, int(ratio * N))`` distinct pool indices drawn uniformly
    (with put-back between tournaments: an individual may win several); in each, a descriptor is
    drawn uniformly among those with at least one eligible (non-NaN) entrant, and the entrant most
    novel on it wins (the first in draw order on ties). A tournament without any eligible entrant is
    skipped. The shortfall is then filled with a uniform sample, without replacement, of the whole
    pool (qd_grasp's ``random.sample``; invalid individuals included), not with copies.
    Returns (n,) int64 pool indices (winners in tournament order, then the fill).
    """
    names = list(novelty)
    if not names or n <= 0:
        return np.zeros(0, np.int64)
    nov = np.stack([np.asarray(novelty[name], np.float64) for name in names])  # (n_bd, N)
    size = nov.shape[1]
    if size < 1:
        raise ValueError("cannot select from an empty pool")
    t = min(size, max(1, int(ratio * size)))
    picks: list[int] = []
    for _ in range(n):
        entrants = rng.choice(size, size=t, replace=False)
        ok = ~np.isnan(nov[:, entrants])  # (n_bd, t)
        live = np.nonzero(ok.any(axis=1))[0]
        if not len(live):
            continue
        j = int(live[int(rng.integers(len(live)))])
        cand = entrants[ok[j]]
        picks.append(int(cand[int(np.argmax(nov[j, cand]))]))
    missing = n - len(picks)
    if missing:
        fill = rng.choice(size, size=missing, replace=missing > size)
        picks.extend(int(i) for i in fill)
    return np.asarray(picks, dtype=np.int64)
