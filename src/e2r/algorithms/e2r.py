"""E2R: Explore-Refine-Regenerate (Huber et al., Algorithm 1)."""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from e2r.algorithms.base import OP_EXPLORE, OP_GAUSSIAN, OP_REFINE, NoveltyAlgorithm
from e2r.core.novelty import GrowingKnn, eligible_rows, growing_novelty, multi_novelty
from e2r.core.operators import explore_refine_sigmas, gaussian_mutation
from e2r.core.selection import most_novel
from e2r.outcome import DEFAULT_ELIGIBILITY, DESCRIPTORS

logger = logging.getLogger(__name__)

APPROACH = ("b4", "b5")
"""Approach descriptors (end-effector pose at T/2)."""
PREHENSION = ("b2", "b3")
"""Prehension descriptors (end-effector pose at first touch)."""


class _SuccessNovelty:
    """One descriptor's novelty within the success archive, kept between regenerations.

    ``index`` holds the eligible successes' descriptors (kept k-d trees); ``row`` (n_s,) int64 is
    each success's row in it (-1: ineligible); ``bound`` (n_s,) float64 an upper bound of its
    novelty within the current archive (NaN: ineligible), exact where ``fresh`` (n_s,) bool.
    Once the archive holds more than k eligible points, adding points can only shrink each of
    a success's k nearest distances, so an exact value stays an upper bound of the later ones.
    """

    def __init__(self, dim: int) -> None:
        self.index = GrowingKnn(dim)
        self.row = np.zeros(0, np.int64)
        self.bound = np.zeros(0)
        self.fresh = np.zeros(0, bool)

    def append(self, desc: np.ndarray, k: int) -> None:
        """Add the descriptors (b, D) (NaN rows: ineligible) of new successes; the new eligible ones
        get their exact novelty, the old ones keep theirs as bounds (or are all recomputed while
        the archive is not bigger than k)."""
        ok = eligible_rows(desc)
        n_before = len(self.index)
        row = np.full(len(desc), -1, np.int64)
        row[ok] = n_before + np.arange(int(ok.sum()))
        self.row = np.concatenate([self.row, row])
        self.bound = np.concatenate([self.bound, np.full(len(desc), np.nan)])
        self.fresh = np.concatenate([self.fresh, np.zeros(len(desc), bool)])
        if not ok.any():
            return
        self.index.extend(desc[ok])
        if n_before <= k:  # values computed on fewer than k + 1 points are no bounds: redo all
            self.update(np.nonzero(self.row >= 0)[0], k)
            return
        self.fresh[:] = False
        self.update(len(self.row) - len(desc) + np.nonzero(ok)[0], k)

    def update(self, rows: np.ndarray, k: int) -> None:
        """Exact novelty of successes ``rows`` (eligible ones) within the archive."""
        if len(rows):
            own = self.row[rows]
            self.bound[rows] = growing_novelty(self.index, self.index.points[own], own, k)
            self.fresh[rows] = True


class E2R(NoveltyAlgorithm):
    """E2R, Algorithm 1 of the paper, as an ask/tell object.

    Each generation g = 1, 2, ...:

    1. **Impatience**: if ``a_s`` is empty and g is a multiple of ``g_i`` (``impatience="paper"``;
       ``"qd_grasp"``: g is more than ``g_i`` after the last restart, see :meth:`_restart_due`), the novelty archive is
       cleared and the population is re-initialised: that ask returns ``mu`` fresh U(-1, 1)
       genomes (counted in the budget), which are told and become the population; the *next* ask
       returns generation g's ``lambda_`` offspring. Such a generation has two ask/tell rounds
       (``next_batch_size`` is ``mu`` for the first one) and never regenerates.
    2. **Regeneration**: if ``a_s`` is non-empty and g is a multiple of ``g_r``, the population is
       replaced by ``n_R = max(1, min(mu, |a_s|) // 2)`` successes most novel on approach
       (novelty(b4) + novelty(b5), each computed within ``a_s`` with k neighbours) plus the
       ``n_R`` most novel on prehension (novelty(b2) + novelty(b3)) among the remaining ones, so at
       most ``2 n_R`` distinct individuals; they keep their stored outcomes (no re-evaluation).
       The novelty within ``a_s`` is kept between regenerations (see :meth:`regeneration_indices`):
       a regeneration costs the new successes plus the few top-ranked ones it re-checks, not an
       all-against-all search; the picks are those of the all-against-all one, bit for bit.
    3. Parents: uniform sample of ``lambda_`` from the population (with replacement only if the
       population is smaller than ``lambda_``). ``mutateER``: before the first success, Gaussian
       mutation of every gene (``sigma``); afterwards each offspring gets, with probability
       ``p_e``, the explore mutation (``sigma_explore`` on way-point 1, ``sigma_tiny`` on
       way-points 2, 3 and the closure gene), otherwise (``p_r = 1 - p_e``) the refine mutation
       (``sigma_small`` on way-point 1, ``sigma_refine`` elsewhere).
    4. Successes go to ``a_s``; novelty (b1..b5, eligible rows only; ``eligibility`` names the
       convention, by default that of the authors' qd_grasp code, see :mod:`e2r.outcome`) of
       population + offspring against population + offspring + archive; ``n_a`` random offspring archived; multiBCSel over
       b1..b5 picks ``mu`` survivors.

    Genome layout: [0:n_arm] way-point 1, [n_arm:2 n_arm] way-point 2, [2 n_arm:3 n_arm]
    way-point 3, then the closure gene; ``n_arm`` defaults to ``(genome_dim - 1) // 3``. Genes past
    ``3 n_arm`` are mutated like way-points 2 and 3.

    Sigma defaults (genes span [-1, 1]; the paper gives none): ``sigma_explore=0.14`` and
    ``sigma_refine=0.05`` come from ``benchmarks/variance_sweep.py`` (they maximise success rate x
    behaviour change of mutated kuka_claw grasps; see docs/variance-sweep.md), ``sigma_small=0.02``
    and ``sigma_tiny=0.01`` are the "small" and "near-zero" ones; ``sigma`` (before the first
    success) is the baselines' Gaussian sigma.

    The keywords of :class:`e2r.algorithms.base.NoveltyAlgorithm` (``archive_mode``,
    ``archive_cap``, ``tournament``, ``b1_bounds``: qd_grasp's variants, docs/fidelity.md) pass through.

    Extra public state: ``n_restarts``, ``n_regenerations``, ``last_regeneration`` (rows of
    ``successes`` that formed the last regenerated population), ``explore_sigma`` and
    ``refine_sigma`` (genome_dim,) vectors.
    """

    name: ClassVar[str] = "e2r"
    descriptor_names: ClassVar[tuple[str, ...]] = ("b1", "b2", "b3", "b4", "b5")

    def __init__(
        self,
        genome_dim: int,
        *,
        seed: int | np.random.SeedSequence,
        mu: int = 100,
        lambda_: int = 50,
        k: int = 15,
        n_a: int = 10,
        p_e: float = 0.5,
        p_r: float = 0.5,
        g_i: int = 500,
        g_r: int = 10,
        sigma: float = 0.1,
        sigma_explore: float = 0.14,
        sigma_refine: float = 0.05,
        sigma_small: float = 0.02,
        sigma_tiny: float = 0.01,
        n_arm: int | None = None,
        indpb: float = 1.0,
        knn_backend: str = "auto",
        eligibility: str = DEFAULT_ELIGIBILITY,
        impatience: str = "paper",
        **kwargs: Any,
    ) -> None:
        base = dict(mu=mu, lambda_=lambda_, k=k, n_a=n_a, sigma=sigma, indpb=indpb, knn_backend=knn_backend,
                    eligibility=eligibility)
        super().__init__(genome_dim, seed=seed, **base, **kwargs)
        if impatience not in ("paper", "qd_grasp"):
            raise ValueError(f"impatience must be 'paper' or 'qd_grasp', got {impatience!r}")
        self.impatience = impatience
        if not (0.0 <= p_e <= 1.0 and abs(p_e + p_r - 1.0) < 1e-9):
            raise ValueError(f"need 0 <= p_e <= 1 and p_e + p_r == 1, got p_e={p_e}, p_r={p_r}")
        if int(g_i) < 1 or int(g_r) < 1:
            raise ValueError(f"g_i and g_r must be >= 1, got {g_i}, {g_r}")
        self.p_e, self.p_r, self.g_i, self.g_r = float(p_e), float(p_r), int(g_i), int(g_r)
        self.sigma_explore, self.sigma_refine = float(sigma_explore), float(sigma_refine)
        self.sigma_small, self.sigma_tiny = float(sigma_small), float(sigma_tiny)
        self.n_arm = (self.genome_dim - 1) // 3 if n_arm is None else int(n_arm)
        self.explore_sigma, self.refine_sigma = explore_refine_sigmas(
            self.genome_dim, self.n_arm, self.sigma_explore, self.sigma_refine, self.sigma_small, self.sigma_tiny
        )
        self._restarted_at = 0  # generation of the last impatience restart (0: none)
        self.n_restarts = 0
        self.n_regenerations = 0
        self.last_regeneration = np.zeros(0, np.int64)  # rows of a_s that formed the last regenerated population
        self._success_novelty: dict[str, _SuccessNovelty] = {}  # kept between regenerations (a cache)
        self._success_novelty_epoch = -1  # epoch of the success archive it was built over

    @property
    def config(self) -> dict[str, Any]:
        return {
            **super().config,
            **{k: getattr(self, k) for k in ("p_e", "p_r", "g_i", "g_r", "sigma_explore", "sigma_refine", "sigma_small", "sigma_tiny")},
            "n_arm": self.n_arm,
            "impatience": self.impatience,
        }

    LATER_PARAMS: ClassVar[dict[str, Any]] = {**NoveltyAlgorithm.LATER_PARAMS, "impatience": "paper"}

    # ------------------------------------------------------------------ impatience
    def _restart_due(self, g: int) -> bool:
        """No success yet, and g is a multiple of ``g_i`` (``impatience="paper"``: generations 500,
        1000, ...), or, ``"qd_grasp"``, more than ``g_i`` generations have passed since the start or
        the last restart (qd_grasp ``evolutionary_process.py:run_qd_local``'s counter: 501, 1002, ...)."""
        if len(self._successes) or self._restarted_at == g:
            return False
        if self.impatience == "qd_grasp":
            return g - self._restarted_at > self.g_i
        return g % self.g_i == 0

    def _restart(self, g: int) -> None:
        logger.info("E2R impatience restart at generation %d (no success after %d rollouts)", g, self._n_evaluated)
        self._archive.clear()
        self._restarted_at = g
        self.n_restarts += 1

    # ------------------------------------------------------------------ regeneration
    def _before_offspring(self, g: int) -> None:
        if len(self._successes) > 0 and g % self.g_r == 0 and self._restarted_at != g:
            self.regenerate()

    def regeneration_indices(self) -> np.ndarray:
        """Rows of ``a_s`` that :meth:`regenerate` would take: approach group first, then prehension.

        Incremental (k-d tree backend): only the new successes' novelty is computed; the others
        keep their last exact value as an upper bound (novelty only falls as the archive grows)
        and are recomputed only while they rank among the candidates, until the top ``n_R`` are
        all exact: the same picks, in the same order, as ranking the exact novelty of all."""
        n_s = len(self._successes)
        n_r = max(1, min(self.mu, n_s) // 2)
        if all(self._incremental_knn(DESCRIPTORS[name]) for name in APPROACH + PREHENSION):
            self._sync_success_novelty()
            approach = self._top_exact(APPROACH, n_r, np.zeros(0, np.int64))
            idx = np.concatenate([approach, self._top_exact(PREHENSION, n_r, approach)])
            return idx if len(idx) else self._no_eligible_success(n_s, n_r)
        desc = self.descriptors(self._successes.descriptor_outcomes)
        names = APPROACH + PREHENSION
        nov = multi_novelty({n: desc[n] for n in names}, {n: desc[n] for n in names}, self.k, True, self.knn_backend)
        approach = most_novel(nov["b4"] + nov["b5"], n_r)
        prehension = nov["b2"] + nov["b3"]
        prehension[approach] = np.nan
        idx = np.concatenate([approach, most_novel(prehension, n_r)])
        return idx if len(idx) else self._no_eligible_success(n_s, n_r)

    def _no_eligible_success(self, n_s: int, n_r: int) -> np.ndarray:
        """The fallback population when no success has eligible approach nor prehension
        descriptors (inconsistent outcomes, or an eligibility convention that masks them): the
        first ``min(n_s, 2 n_R)`` successes, said in one warning line."""
        n = min(n_s, 2 * n_r)
        logger.warning("E2R regeneration: none of the %d successes has eligible approach (b4 + b5) or prehension "
                       "(b2 + b3) descriptors, so novelty cannot rank them; the population is the first %d "
                       "successes instead (check the outcomes' descriptors and the eligibility convention)", n_s, n)
        return np.arange(n)

    def _sync_success_novelty(self) -> None:
        """Bring the kept success-archive novelty up to the archive (new rows only)."""
        n_s = len(self._successes)
        done = len(next(iter(self._success_novelty.values())).row) if self._success_novelty else 0
        if done > n_s or self._success_novelty_epoch != self._successes.epoch:  # archive replaced: start over
            self._success_novelty, done = {}, 0
            self._success_novelty_epoch = self._successes.epoch
        if done == n_s:
            return
        desc = self.descriptors(self._successes.descriptor_outcomes[done:n_s])
        for name in APPROACH + PREHENSION:
            d = np.asarray(desc[name], np.float64)
            self._success_novelty.setdefault(name, _SuccessNovelty(d.shape[1])).append(d, self.k)

    def _top_exact(self, names: tuple[str, str], n: int, exclude: np.ndarray) -> np.ndarray:
        """``most_novel`` of the summed exact novelty on ``names``, ``exclude`` rows left out,
        recomputing stale bounds until the top ``n`` are all exact."""
        a, b = (self._success_novelty[name] for name in names)
        while True:
            score = a.bound + b.bound
            score[exclude] = np.nan
            cand = most_novel(score, 2 * n)
            exact = a.fresh[cand] & b.fresh[cand]
            if exact[:n].all():
                return cand[:n]
            stale = cand[~exact]
            for s in (a, b):
                s.update(stale[~s.fresh[stale]], self.k)

    def regenerate(self) -> None:
        """Replace the population by the most novel successes (see the class docstring)."""
        idx = self.regeneration_indices()
        self._population = np.array(self._successes.genomes[idx])
        self._pop_outcomes = self._successes.rows(idx)
        self.last_regeneration = idx
        self.n_regenerations += 1
        logger.debug("E2R regeneration: %d individuals from %d successes", len(idx), len(self._successes))

    # ------------------------------------------------------------------ mutateER
    def mutate(self, parents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``mutateER``: Gaussian before the first success, then explore (prob. p_e) or refine."""
        rng = self._rng["mutation"]
        if len(self._successes) == 0:
            return gaussian_mutation(parents, self.sigma, rng, self.indpb), np.full(len(parents), OP_GAUSSIAN, np.int8)
        explore = rng.random(len(parents)) < self.p_e
        sigma = np.where(explore[:, None], self.explore_sigma, self.refine_sigma)
        ops = np.where(explore, OP_EXPLORE, OP_REFINE).astype(np.int8)
        return gaussian_mutation(parents, sigma, rng, self.indpb), ops

    # ------------------------------------------------------------------ checkpointing
    def _extra_state(self) -> dict[str, Any]:
        return {
            **super()._extra_state(),
            "e2r": {
                "restarted_at": self._restarted_at,
                "n_restarts": self.n_restarts,
                "n_regenerations": self.n_regenerations,
                "last_regeneration": self.last_regeneration.copy(),
            },
        }

    def _load_extra_state(self, state: Mapping[str, Any]) -> None:
        super()._load_extra_state(state)
        e = state["e2r"]
        self._restarted_at, self.n_restarts = int(e["restarted_at"]), int(e["n_restarts"])
        self.n_regenerations = int(e["n_regenerations"])
        self.last_regeneration = np.array(e["last_regeneration"], np.int64)
        self._success_novelty = {}  # rebuilt from the success archive at the next regeneration
