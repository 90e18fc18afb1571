"""Success rate, repertoire size and the campaign statistics (Wilson, Student t, exact Mann-Whitney U,
Holm-Bonferroni)."""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from statistics import NormalDist
from typing import Any

import numpy as np

from e2r.errors import MetricsError

log = logging.getLogger(__name__)

# ----------------------------------------------------------------------------------------------
# success and size


def run_success(n_successes: int) -> bool:
    """Whether a run found at least one successful grasp (the paper's per-run success)."""
    return int(n_successes) > 0


def repertoire_size(repertoire: Any) -> int:
    """Number of successful grasps of a run: ``len`` of a Repertoire, of a ``rollout_index`` array
    or of any sized container; a summary mapping gives its ``"successes"`` entry."""
    if isinstance(repertoire, Mapping):
        if "successes" in repertoire:
            return int(repertoire["successes"])
        if "rollout_index" in repertoire:
            return int(len(repertoire["rollout_index"]))
        raise MetricsError("repertoire_size: the mapping has neither 'successes' nor 'rollout_index'")
    if isinstance(repertoire, (int, np.integer)):
        return int(repertoire)
    return int(len(repertoire))


def rollouts_to_first_success(source: Any) -> int | None:
    """Rollouts evaluated (budget order) up to and including the first success, i.e. the 0-based
    index of the first successful rollout plus one; None when the run found no success.

    ``source`` is an array of the successes' 0-based ``rollout_index``, a ``summary.json`` mapping,
    or the per-generation records of ``metrics.jsonl`` (a sequence of mappings with
    ``first_success_rollout``). Note ``summary.json``'s ``first_success_rollout`` is the 0-based index.
    """
    if source is None:
        return None
    if isinstance(source, Mapping):
        r = source.get("first_success_rollout")
        if r is None and "rollout_index" in source:
            return rollouts_to_first_success(np.asarray(source["rollout_index"]))
        return None if r is None else int(r) + 1
    if isinstance(source, Sequence) and not isinstance(source, (str, bytes)) and source and isinstance(source[0], Mapping):
        for rec in source:
            r = rec.get("first_success_rollout")
            if r is not None:
                return int(r) + 1
        return None
    idx = np.asarray(source)
    if idx.size == 0:
        return None
    return int(idx.min()) + 1


# ----------------------------------------------------------------------------------------------
# statistics


def _z(confidence: float) -> float:
    if not 0.0 < confidence < 1.0:
        raise MetricsError(f"confidence must be in (0, 1), got {confidence}")
    return NormalDist().inv_cdf(0.5 + confidence / 2.0)


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval ``(lo, hi)`` of a proportion ``successes / n`` (e.g. successful runs out
    of ``n`` seeds); exact 0 / 1 bounds at 0 and ``n`` successes."""
    k, n = int(successes), int(n)
    if n <= 0 or not 0 <= k <= n:
        raise MetricsError(f"wilson_interval needs 0 <= successes <= n and n >= 1, got {k} / {n}")
    z = _z(confidence)
    p = k / n
    z2n = z * z / n
    centre = (p + z2n / 2.0) / (1.0 + z2n)
    half = z * math.sqrt(p * (1.0 - p) / n + z2n / (4.0 * n)) / (1.0 + z2n)
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def mean_ci(values: Iterable[float], confidence: float = 0.95) -> tuple[float, float, float]:
    """``(mean, lo, hi)``: mean and Student-t confidence interval of ``values`` (sample std, ddof=1).

    With n >= 2 values that are all equal the sample std is 0, so the t-interval is, by its
    definition, zero-width: ``(m, m, m)`` (the data show no spread; it is not a claim of certainty,
    and a report should show n beside it). With a single value the sample std, hence the interval,
    is undefined: the bounds are NaN (not a zero-width interval). An empty sample raises
    :class:`~e2r.errors.MetricsError`."""
    from scipy.stats import t

    v = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, dtype=np.float64).reshape(-1)
    if len(v) == 0:
        raise MetricsError("mean_ci of an empty sample")
    _z(confidence)
    m = float(v.mean())
    if len(v) < 2:
        return m, math.nan, math.nan
    sem = float(v.std(ddof=1)) / math.sqrt(len(v))
    if sem == 0.0:
        return m, m, m
    h = float(t.ppf(0.5 + confidence / 2.0, len(v) - 1)) * sem
    return m, m - h, m + h


def holm(p_values: Iterable[float]) -> np.ndarray:
    """Holm-Bonferroni adjusted p-values of a family of ``m`` tests, in the input order.

    With the raw p-values sorted ascending, ``p_(1) <= ... <= p_(m)``, the adjusted value of the
    i-th is ``max_{j <= i} min(1, (m - j + 1) p_(j))`` (step-down; monotone in the raw p). Rejecting
    where the adjusted value is below alpha controls the family-wise error rate at alpha, under any
    dependence between the tests. Example: ``[0.01, 0.04, 0.03]`` gives ``[0.03, 0.06, 0.06]``.
    An empty family gives an empty array; NaN or values outside [0, 1] raise MetricsError."""
    p = np.asarray(list(p_values) if not isinstance(p_values, np.ndarray) else p_values, np.float64).reshape(-1)
    if np.isnan(p).any() or (p < 0).any() or (p > 1).any():
        raise MetricsError(f"holm needs p-values in [0, 1], got {p.tolist()}")
    m = len(p)
    order = np.argsort(p, kind="stable")
    scaled = np.minimum(1.0, (m - np.arange(m)) * p[order])
    out = np.empty(m)
    out[order] = np.maximum.accumulate(scaled)
    return out


def _rank_sum_counts(doubled_ranks: np.ndarray, n1: int) -> np.ndarray:
    """``counts[s]``: number of size-``n1`` subsets of the pooled sample whose doubled mid-rank sum
    is ``s`` (exact null distribution of the rank sum under random assignment, ties included).
    Dynamic programming over the pooled values, float64 counts (exact up to 2**53)."""
    total = int(doubled_ranks.sum())
    dp = np.zeros((n1 + 1, total + 1))
    dp[0, 0] = 1.0
    for i, r in enumerate(doubled_ranks.astype(np.int64)):
        for j in range(min(i + 1, n1), 0, -1):  # descending j: each value is used at most once
            dp[j, r:] += dp[j - 1, : total + 1 - r]
    return dp[n1]


MANN_WHITNEY_EXACT_MAX = 100
"""Largest pooled sample size for which :func:`mann_whitney` computes the exact distribution."""


def mann_whitney(a: Iterable[float], b: Iterable[float]) -> float:
    """Two-sided Mann-Whitney U p-value of samples ``a`` and ``b``, exact with ties.

    The null distribution is that of the statistic (the sum of ``a``'s mid-ranks, equivalently U)
    over all ``C(n1 + n2, n1)`` equally likely assignments of the pooled values to the two samples,
    ties kept as they are (the permutation test of ``scipy.stats.permutation_test`` with every
    permutation, computed by dynamic programming instead of enumeration). The p-value is
    ``min(1, 2 min(P(U >= u), P(U <= u)))``, as in scipy's exact method without ties, so that 5
    values of 1 against 5 of 0 give 2 / 252 = 0.0079 and 1 of 5 against 0 of 5 gives 1.0 (scipy's
    default normal approximation gives 0.004 and 0.42 there). 1.0 when all values are equal.
    Pooled samples larger than :data:`MANN_WHITNEY_EXACT_MAX` use scipy's tie-corrected normal
    approximation.
    """
    from scipy.stats import mannwhitneyu, rankdata

    a = np.asarray(list(a) if not isinstance(a, np.ndarray) else a, dtype=np.float64).reshape(-1)
    b = np.asarray(list(b) if not isinstance(b, np.ndarray) else b, dtype=np.float64).reshape(-1)
    if len(a) == 0 or len(b) == 0:
        raise MetricsError("mann_whitney needs two non-empty samples")
    both = np.concatenate([a, b])
    if np.isnan(both).any():
        raise MetricsError("mann_whitney got NaN values; drop them first")
    if np.all(both == both[0]):
        return 1.0
    if len(both) > MANN_WHITNEY_EXACT_MAX:
        return float(mannwhitneyu(a, b, alternative="two-sided", method="asymptotic").pvalue)
    doubled = np.rint(2.0 * rankdata(both)).astype(np.int64)  # mid-ranks are multiples of 1/2
    counts = _rank_sum_counts(doubled, len(a))
    observed = int(doubled[: len(a)].sum())
    total = counts.sum()
    upper = counts[observed:].sum() / total
    lower = counts[: observed + 1].sum() / total
    return float(min(1.0, 2.0 * min(upper, lower)))


