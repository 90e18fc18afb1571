"""Random baseline (GB ``random_search``, QDG ``random``): no novelty, no archive."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from e2r.algorithms.base import Algorithm
from e2r.core.selection import sample_indices
from e2r.outcome import Outcomes


class RandomSearch(Algorithm):
    """Parents drawn uniformly (without replacement) from the population, Gaussian mutation
    (``sigma``, clipped to [-1, 1]); the next population is a uniform random sample without
    replacement of ``mu`` individuals of population + offspring. Invalid rollouts are treated like
    any other individual. Constructor: see :class:`~e2r.algorithms.base.Algorithm`."""

    name: ClassVar[str] = "random"

    def _update(self, genomes: np.ndarray, outcomes: Outcomes) -> dict[str, Any]:
        pool_g, pool_o = self._pool(genomes, outcomes)
        selected = np.sort(sample_indices(len(pool_g), self.mu, self._rng["selection"]))
        survived = self._install(pool_g, pool_o, selected, len(genomes))
        return {"novelty": {}, "survived": survived, "archived": np.zeros(len(genomes), bool)}
