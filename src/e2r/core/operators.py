"""Variation operators on genome batches in [-1, 1] (pure numpy, explicit Generators)."""

from __future__ import annotations

import numpy as np

LOW, HIGH = -1.0, 1.0
"""Genome bounds: every gene lives in [-1, 1]."""


def uniform_genomes(n: int, genome_dim: int, rng: np.random.Generator) -> np.ndarray:
    """(n, genome_dim) float64 genomes drawn from U(-1, 1) per gene (``initPop``)."""
    return rng.uniform(LOW, HIGH, size=(n, genome_dim))


def gaussian_mutation(
    genomes: np.ndarray, sigma: float | np.ndarray, rng: np.random.Generator, indpb: float = 1.0
) -> np.ndarray:
    """Add N(0, sigma^2) to each gene with probability ``indpb``, then clip to [-1, 1] (no wrap).

    ``genomes`` (n, d); ``sigma`` a scalar, a per-gene (d,) vector or a per-individual (n, d)
    array. Returns a new (n, d) array. Noise is drawn for every gene whatever ``indpb`` (and the
    mask only when ``indpb < 1``), so the random stream does not depend on the values.
    """
    genomes = np.asarray(genomes, dtype=np.float64)
    sigma = np.broadcast_to(np.asarray(sigma, dtype=np.float64), genomes.shape)
    noise = rng.standard_normal(genomes.shape) * sigma
    if indpb < 1.0:
        noise = noise * (rng.random(genomes.shape) < indpb)
    return np.clip(genomes + noise, LOW, HIGH)


def explore_refine_sigmas(
    genome_dim: int, n_arm: int, sigma_explore: float, sigma_refine: float, sigma_small: float, sigma_tiny: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per-gene sigmas (d,) of E2R's explore and refine mutations.

    Layout: genes [0:n_arm] way-point 1 (approach), [n_arm:3 n_arm] way-points 2 and 3, then the
    closure gene (and any extra gene). Explore: ``sigma_explore`` (large) on way-point 1,
    ``sigma_tiny`` on the rest. Refine: ``sigma_small`` on way-point 1, ``sigma_refine`` (large) on
    the rest.
    """
    if not (1 <= n_arm and 3 * n_arm <= genome_dim):
        raise ValueError(f"need 1 <= n_arm and 3 * n_arm <= genome_dim, got n_arm={n_arm}, genome_dim={genome_dim}")
    wp1 = np.arange(genome_dim) < n_arm
    explore = np.where(wp1, sigma_explore, sigma_tiny)
    refine = np.where(wp1, sigma_small, sigma_refine)
    return explore, refine
