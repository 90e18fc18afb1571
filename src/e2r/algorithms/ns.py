"""Plain Novelty Search on one descriptor: b1..b5 concatenated (17 dims), ineligible parts = 0."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from e2r.algorithms.base import NoveltyAlgorithm
from e2r.core.selection import most_novel, refill
from e2r.outcome import DESCRIPTORS, Outcomes

NS_DESCRIPTOR = "ns"
"""Name of NS's single descriptor."""


class NS(NoveltyAlgorithm):
    """Novelty Search (paper's NS baseline; GB ``ns_nov``).

    * Descriptor ``"ns"`` (n, 17) = concatenation of b1, b2, b3, b4, b5, each ineligible block set
      to 0 (paper convention); invalid rollouts get a NaN row and take no part (not scored, archived
      or selected unless the population has to be refilled).
    * Novelty of population + offspring against population + offspring + archive (k nearest).
    * Archive: ``n_a`` offspring per generation, drawn at random (``archive_mode="random"``,
      default, as in NSMBS/E2R), or the ``n_a`` most novel offspring (``"novelty"``, GB's NS);
      ``archive_cap`` and ``b1_bounds`` as in :class:`e2r.algorithms.base.NoveltyAlgorithm`.
    * Survivors: the ``mu`` most novel of population + offspring (refilled with copies if fewer
      are valid). Parents: uniform without replacement.

    Constructor: ``NS(genome_dim, *, seed, mu=100, lambda_=50, k=15, n_a=10, sigma=0.1,
    indpb=1.0, knn_backend="auto", eligibility="qd_grasp", archive_mode="random")``.
    """

    name: ClassVar[str] = "ns"
    descriptor_names: ClassVar[tuple[str, ...]] = (NS_DESCRIPTOR,)

    LATER_PARAMS: ClassVar[dict[str, Any]] = {"archive_cap": 0, "tournament": 0.0, "b1_bounds": []}
    """``archive_mode`` is not one: NS had it from the start (it is in every NS run's digest)."""

    def __init__(self, genome_dim: int, *, seed: int | np.random.SeedSequence, **kwargs: Any) -> None:
        super().__init__(genome_dim, seed=seed, **kwargs)
        if self.tournament:
            raise ValueError("NS selects by novelty truncation: tournament (multiBCSel's) must stay 0")

    def descriptors(self, outcomes: Outcomes) -> dict[str, np.ndarray]:
        eligible = outcomes.eligible_under(self.eligibility)
        parts = []
        for name in DESCRIPTORS:
            b = np.array(getattr(outcomes, name), np.float64)
            if name == "b1":
                b = self._clip_b1(b)
            ok = eligible[name][:, None] & np.isfinite(b)
            parts.append(np.where(ok, b, 0.0))
        bd = np.concatenate(parts, axis=1)
        bd[~np.asarray(outcomes.valid, bool)] = np.nan
        return {NS_DESCRIPTOR: bd}

    def _select(self, novelty: Mapping[str, np.ndarray], n_pool: int) -> np.ndarray:
        return refill(most_novel(novelty[NS_DESCRIPTOR], self.mu), self.mu, n_pool, self._rng["selection"])
