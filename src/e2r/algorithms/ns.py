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
      default, as in NSMBS/E2R), or the ``n_a`` most novel offspring (``"novelty"``, GB's NS).
    * Survivors: the ``mu`` most novel of population + offspring (refilled with copies if fewer
      are valid). Parents: uniform without replacement.

    Constructor: ``NS(genome_dim, *, seed, mu=100, lambda_=50, k=15, n_a=10, sigma=0.1,
    indpb=1.0, knn_backend="auto", eligibility="qd_grasp", archive_mode="random")``.
    """

    name: ClassVar[str] = "ns"
    descriptor_names: ClassVar[tuple[str, ...]] = (NS_DESCRIPTOR,)

    def __init__(
        self, genome_dim: int, *, seed: int | np.random.SeedSequence, archive_mode: str = "random", **kwargs: Any
    ) -> None:
        super().__init__(genome_dim, seed=seed, **kwargs)
        if archive_mode not in ("random", "novelty"):
            raise ValueError(f"archive_mode must be 'random' or 'novelty', got {archive_mode!r}")
        self.archive_mode = archive_mode

    @property
    def config(self) -> dict[str, Any]:
        return {**super().config, "archive_mode": self.archive_mode}

    def descriptors(self, outcomes: Outcomes) -> dict[str, np.ndarray]:
        eligible = outcomes.eligible_under(self.eligibility)
        parts = []
        for name in DESCRIPTORS:
            b = np.array(getattr(outcomes, name), np.float64)
            ok = eligible[name][:, None] & np.isfinite(b)
            parts.append(np.where(ok, b, 0.0))
        bd = np.concatenate(parts, axis=1)
        bd[~np.asarray(outcomes.valid, bool)] = np.nan
        return {NS_DESCRIPTOR: bd}

    def _archive_choice(self, off_desc: Mapping[str, np.ndarray], off_nov: Mapping[str, np.ndarray]) -> np.ndarray:
        if self.archive_mode == "random":
            return super()._archive_choice(off_desc, off_nov)
        return np.sort(most_novel(off_nov[NS_DESCRIPTOR], self.n_a))

    def _select(self, novelty: Mapping[str, np.ndarray], n_pool: int) -> np.ndarray:
        return refill(most_novel(novelty[NS_DESCRIPTOR], self.mu), self.mu, n_pool, self._rng["selection"])
