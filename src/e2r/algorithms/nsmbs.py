"""NSMBS (Morel et al. 2022): novelty search with multiple behaviour descriptors and multiBCSel."""

from __future__ import annotations

from typing import ClassVar

from e2r.algorithms.base import NoveltyAlgorithm


class NSMBS(NoveltyAlgorithm):
    """NSMBS (GB ``ns_rand_multi_bd``) on descriptors b1, b2, b3, b5.

    Parents: uniform sample (without replacement) of ``lambda_`` from the population; Gaussian
    mutation (``sigma``); per-descriptor novelty over eligible individuals of population + offspring
    against population + offspring + archive; ``n_a`` random offspring archived per generation;
    survivors by :func:`e2r.core.selection.multi_bc_select`, refilled to ``mu`` with copies.

    Constructor: ``NSMBS(genome_dim, *, seed, mu=100, lambda_=50, k=15, n_a=10, sigma=0.1,
    indpb=1.0, knn_backend="auto", eligibility="qd_grasp")``.
    """

    name: ClassVar[str] = "nsmbs"
    descriptor_names: ClassVar[tuple[str, ...]] = ("b1", "b2", "b3", "b5")
