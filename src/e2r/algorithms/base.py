"""Common ask/tell machinery of the four algorithms (Random, NS, NSMBS, E2R).

Usage order (enforced)::

    algo = E2R(genome_dim=22, seed=0)
    while algo.n_evaluated + algo.next_batch_size <= budget:
        genomes = algo.ask()                  # (n, genome_dim) float64 in [-1, 1]
        info = algo.tell(genomes, evaluate(genomes))

The first ask returns the ``mu`` initial genomes (generation 0); every later ask returns the
``lambda_`` offspring of the next generation, except an E2R impatience restart, which first asks
for ``mu`` fresh genomes (see :class:`e2r.algorithms.e2r.E2R`). Every told rollout counts in
``n_evaluated``. The repertoire is :attr:`Algorithm.successes`: every successful rollout told so far.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import fields
from typing import Any, ClassVar

import numpy as np

from e2r.core.archive import ArrayStore, SuccessArchive
from e2r.core.novelty import KDTREE_MAX_DIM, GrowingKnn, eligible_rows, growing_novelty, multi_novelty
from e2r.core.operators import gaussian_mutation, uniform_genomes
from e2r.core.selection import most_novel, multi_bc_select, multi_bc_tournament, refill, sample_indices
from e2r.outcome import DEFAULT_ELIGIBILITY, DESCRIPTORS, Outcomes, check_eligibility

logger = logging.getLogger(__name__)

OPERATORS: tuple[str, ...] = ("init", "gaussian", "explore", "refine")
"""Operator codes reported in ``info["operator"]``: index -> name."""
OP_INIT, OP_GAUSSIAN, OP_EXPLORE, OP_REFINE = range(4)

FORMAT = "e2r.algorithm/1"
"""``state_dict()["format"]``."""


def _outcomes_state(out: Outcomes) -> dict:
    return {f.name: np.array(getattr(out, f.name)) for f in fields(Outcomes)}


def _outcomes_from_state(state: Mapping) -> Outcomes:
    return Outcomes(**{f.name: np.array(state[f.name]) for f in fields(Outcomes)})


class Algorithm:
    """Base ask/tell algorithm over numpy batches; subclasses define :meth:`_update`.

    Args:
        genome_dim: genes per genome.
        seed: int or ``numpy.random.SeedSequence``; one Generator per component (``RNG_NAMES``) is
            spawned from it. The global ``np.random`` is never used.
        mu: population size (initial population and survivors).
        lambda_: offspring per generation.
        sigma: Gaussian mutation std per gene (genes span [-1, 1]), default 0.1: the baselines' and
            E2R's before its first success (E2R's own variances: docs/variance-sweep.md).
        indpb: per-gene mutation probability.
    """

    name: ClassVar[str] = "base"
    LATER_PARAMS: ClassVar[dict[str, Any]] = {}
    """Hyper-parameters added after e2r 0.1, with the default that gives the old behaviour: a run
    or checkpoint made before one existed holds it at this value (its ``config.json`` digest
    leaves it out while it has it, so old runs resume; see :meth:`e2r.runs.run.RunConfig.digest`)."""
    RNG_NAMES: ClassVar[tuple[str, ...]] = ("init", "parents", "mutation", "archive", "selection")

    def __init__(
        self,
        genome_dim: int,
        *,
        seed: int | np.random.SeedSequence,
        mu: int = 100,
        lambda_: int = 50,
        sigma: float = 0.1,
        indpb: float = 1.0,
    ) -> None:
        if int(genome_dim) < 1 or int(mu) < 1 or int(lambda_) < 1:
            raise ValueError(f"genome_dim, mu and lambda_ must be >= 1, got {genome_dim}, {mu}, {lambda_}")
        if sigma < 0 or not 0.0 <= indpb <= 1.0:
            raise ValueError(f"need sigma >= 0 and 0 <= indpb <= 1, got sigma={sigma}, indpb={indpb}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer, np.random.SeedSequence)):
            raise TypeError(f"seed must be an int or a numpy.random.SeedSequence, got {type(seed).__name__}")
        self.genome_dim, self.mu, self.lambda_ = int(genome_dim), int(mu), int(lambda_)
        self.sigma, self.indpb = float(sigma), float(indpb)
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(int(seed))
        children = ss.spawn(len(self.RNG_NAMES))
        self._rng = {n: np.random.Generator(np.random.PCG64(c)) for n, c in zip(self.RNG_NAMES, children)}
        self._population = np.zeros((0, self.genome_dim))
        self._pop_outcomes: Outcomes | None = None
        self._successes = SuccessArchive(self.genome_dim)
        self._generation = 0
        self._n_evaluated = 0
        self._pending: dict[str, Any] | None = None
        self._initial_genomes = np.zeros((0, self.genome_dim))

    # ------------------------------------------------------------------ public read-only state
    @property
    def config(self) -> dict[str, Any]:
        """Hyper-parameters (python scalars); checked by :meth:`load_state_dict`."""
        return {
            "genome_dim": self.genome_dim,
            "mu": self.mu,
            "lambda_": self.lambda_,
            "sigma": self.sigma,
            "indpb": self.indpb,
        }

    @property
    def generation(self) -> int:
        """Completed generations (0 until the first offspring batch has been told)."""
        return self._generation

    @property
    def n_evaluated(self) -> int:
        """Rollouts told so far (initial and restart populations included)."""
        return self._n_evaluated

    @property
    def successes(self) -> SuccessArchive:
        """The success archive ``a_s`` = the repertoire (genomes, outcomes, rollout_index, generation)."""
        return self._successes

    @property
    def population(self) -> np.ndarray:
        """(n_pop, genome_dim) current population (n_pop = mu, or fewer right after a regeneration)."""
        return self._population

    @property
    def population_outcomes(self) -> Outcomes | None:
        """Outcomes of :attr:`population` rows (None before the initial population is told)."""
        return self._pop_outcomes

    @property
    def pending_genomes(self) -> np.ndarray | None:
        """Genomes asked and not yet told (e.g. to re-evaluate after resuming), else None."""
        return None if self._pending is None else self._pending["genomes"].copy()

    @property
    def next_batch_size(self) -> int:
        """Size of the batch the next :meth:`ask` returns (or, between ask and tell, of the pending one)."""
        if self._pending is not None:
            return len(self._pending["genomes"])
        if self._pop_outcomes is None or self._restart_due(self._generation + 1):
            return self.mu
        return self.lambda_

    def set_initial_genomes(self, genomes: np.ndarray) -> None:
        """Seed generation 0 with given genomes (k, genome_dim) in [-1, 1] (e.g. stored grasps):
        the first ``min(k, mu)`` rows of the initial population are these, the others U(-1, 1) as
        usual (the init stream draws all ``mu`` either way). Impatience restarts stay uniform.
        Call before the first :meth:`ask`; it is not part of :meth:`state_dict` (a resumed run that
        has told generation 0 no longer needs it)."""
        g = np.array(genomes, dtype=np.float64)
        if g.ndim != 2 or g.shape[1] != self.genome_dim:
            raise ValueError(f"initial genomes must have shape (k, {self.genome_dim}), got {g.shape}")
        if not np.isfinite(g).all() or np.abs(g).max(initial=0.0) > 1.0 + 1e-9:
            raise ValueError("initial genomes must be finite and within [-1, 1]")
        if self._n_evaluated or self._pending is not None:
            raise RuntimeError("set_initial_genomes() must be called before the first ask()")
        self._initial_genomes = np.clip(g, -1.0, 1.0)

    # ------------------------------------------------------------------ ask / tell
    def ask(self) -> np.ndarray:
        """Genomes to evaluate next: the (mu, genome_dim) initial/restart population, else (lambda_, genome_dim)
        offspring. Raises RuntimeError if the previous batch has not been told."""
        if self._pending is not None:
            raise RuntimeError(
                f"ask() called twice: tell() the pending batch of {len(self._pending['genomes'])} genomes "
                "(see pending_genomes) before asking again"
            )
        g = self._generation + 1
        if self._pop_outcomes is None:
            kind, gen = "init", 0
        elif self._restart_due(g):
            self._restart(g)
            kind, gen = "init", g
        else:
            kind, gen = "offspring", g
        if kind == "init":
            genomes = uniform_genomes(self.mu, self.genome_dim, self._rng["init"])
            if gen == 0 and len(self._initial_genomes):
                k = min(len(self._initial_genomes), self.mu)
                genomes[:k] = self._initial_genomes[:k]
            ops = np.full(self.mu, OP_INIT, np.int8)
        else:
            self._before_offspring(g)
            parents = sample_indices(len(self._population), self.lambda_, self._rng["parents"])
            genomes, ops = self.mutate(self._population[parents])
        self._pending = {"kind": kind, "generation": gen, "genomes": genomes, "operator": ops}
        return genomes.copy()

    def tell(self, genomes: np.ndarray, outcomes: Outcomes) -> dict[str, Any]:
        """Report the outcomes of the genomes returned by the last :meth:`ask`.

        Returns per-individual info over the told batch, each (n,): ``novelty`` (dict descriptor
        name -> novelty, NaN where ineligible; empty for Random), ``survived`` (bool, in the new
        population), ``archived`` (bool, added to the novelty archive), ``success`` (bool, added to
        ``successes``), ``operator`` (int8 code, see ``OPERATORS``), ``rollout_index`` (int64).
        """
        if self._pending is None:
            raise RuntimeError("tell() called without a pending ask(): call ask(), evaluate its genomes, then tell()")
        genomes = self._check_batch(genomes, outcomes)
        pending = self._pending
        n = len(genomes)
        outcomes = outcomes[np.arange(n)]  # private copy
        rollout_index = self._n_evaluated + np.arange(n, dtype=np.int64)
        success = np.asarray(outcomes.valid, bool) & np.asarray(outcomes.success, bool)
        if success.any():
            self._successes.add(genomes[success], outcomes[success], rollout_index[success], pending["generation"])
        self._n_evaluated += n
        if pending["kind"] == "init":
            self._population, self._pop_outcomes = genomes, outcomes
            info = self._after_init()
        else:
            info = self._update(genomes, outcomes)
            self._generation = pending["generation"]
        self._pending = None
        info.update(success=success, operator=pending["operator"].copy(), rollout_index=rollout_index)
        return info

    def _check_batch(self, genomes: np.ndarray, outcomes: Outcomes) -> np.ndarray:
        expected = (len(self._pending["genomes"]), self.genome_dim)
        genomes = np.array(genomes, dtype=np.float64)
        if genomes.shape != expected:
            raise ValueError(f"tell() expected genomes of shape {expected} (the last ask()), got {genomes.shape}")
        if not np.isfinite(genomes).all() or np.abs(genomes).max(initial=0.0) > 1.0 + 1e-9:
            raise ValueError("tell() genomes must be finite and within [-1, 1]")
        if not isinstance(outcomes, Outcomes):
            raise TypeError(f"tell() expected an e2r.outcome.Outcomes, got {type(outcomes).__name__}")
        n = expected[0]
        for name in ("valid", "success", "touched"):
            if np.shape(getattr(outcomes, name)) != (n,):
                raise ValueError(f"outcomes.{name} must have shape ({n},), got {np.shape(getattr(outcomes, name))}")
        for name, dim in DESCRIPTORS.items():
            if np.shape(getattr(outcomes, name)) != (n, dim):
                got = np.shape(getattr(outcomes, name))
                raise ValueError(f"outcomes.{name} must have shape ({n}, {dim}), got {got}")
        return np.clip(genomes, -1.0, 1.0)

    # ------------------------------------------------------------------ hooks
    def mutate(self, parents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Offspring (n, d) of ``parents`` (n, d) and their (n,) int8 operator codes (uses the mutation stream)."""
        children = gaussian_mutation(parents, self.sigma, self._rng["mutation"], self.indpb)
        return children, np.full(len(parents), OP_GAUSSIAN, np.int8)

    def _restart_due(self, g: int) -> bool:
        """Whether generation ``g`` starts with a fresh population (pure predicate; E2R impatience)."""
        return False

    def _restart(self, g: int) -> None:
        """Side effects of a restart decided for generation ``g``."""

    def _before_offspring(self, g: int) -> None:
        """Hook before the parents of generation ``g`` are drawn (E2R regeneration)."""

    def _after_init(self) -> dict[str, Any]:
        """Info for a told initial/restart population (already installed as the population)."""
        n = len(self._population)
        return {"novelty": {}, "survived": np.ones(n, bool), "archived": np.zeros(n, bool)}

    def _update(self, genomes: np.ndarray, outcomes: Outcomes) -> dict[str, Any]:
        """Install the next population from population + offspring; return the offspring's info."""
        raise NotImplementedError

    def _install(
        self, pool_genomes: np.ndarray, pool_outcomes: Outcomes, selected: np.ndarray, n_off: int
    ) -> np.ndarray:
        """Make ``pool[selected]`` the population; return the (n_off,) survived mask of the offspring
        (the last ``n_off`` pool rows)."""
        self._population, self._pop_outcomes = pool_genomes[selected], pool_outcomes[selected]
        survived = np.zeros(len(pool_genomes), bool)
        survived[selected] = True
        return survived[len(pool_genomes) - n_off :]

    def _pool(self, genomes: np.ndarray, outcomes: Outcomes) -> tuple[np.ndarray, Outcomes]:
        """Population + offspring (population rows first)."""
        return np.concatenate([self._population, genomes]), Outcomes.concatenate([self._pop_outcomes, outcomes])

    # ------------------------------------------------------------------ checkpointing
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume: numpy arrays, python scalars, strings and nested dicts only
        (no pickle). Generators are stored as ``bit_generator.state`` dicts."""
        pending = {}
        if self._pending is not None:
            pending = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in self._pending.items()}
        return {
            "format": FORMAT,
            "algorithm": self.name,
            "config": self.config,
            "generation": self._generation,
            "n_evaluated": self._n_evaluated,
            "pending": pending,
            "rng": {n: r.bit_generator.state for n, r in self._rng.items()},
            "population": {}
            if self._pop_outcomes is None
            else {"genomes": self._population.copy(), "outcomes": _outcomes_state(self._pop_outcomes)},
            "successes": self._successes.state_dict(),
            **self._extra_state(),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore :meth:`state_dict` output into this object (built with the same config)."""
        if state.get("format") != FORMAT or state.get("algorithm") != self.name:
            raise ValueError(f"state is {state.get('format')}/{state.get('algorithm')}, expected {FORMAT}/{self.name}")
        saved = {**{k: v for k, v in self.LATER_PARAMS.items() if k in self.config}, **state["config"]}
        diff = {k: (v, saved.get(k)) for k, v in self.config.items() if saved.get(k) != v}
        if diff or set(saved) != set(self.config):
            raise ValueError(f"state was saved with another config (this object vs state): {diff}")
        self._generation, self._n_evaluated = int(state["generation"]), int(state["n_evaluated"])
        p = state["pending"]
        self._pending = (
            None
            if not p
            else {
                "kind": str(p["kind"]),
                "generation": int(p["generation"]),
                "genomes": np.array(p["genomes"], np.float64),
                "operator": np.array(p["operator"], np.int8),
            }
        )
        for n, r in self._rng.items():
            r.bit_generator.state = state["rng"][n]
        pop = state["population"]
        if pop:
            self._population = np.array(pop["genomes"], np.float64).reshape(-1, self.genome_dim)
            self._pop_outcomes = _outcomes_from_state(pop["outcomes"])
        else:
            self._population, self._pop_outcomes = np.zeros((0, self.genome_dim)), None
        self._successes.load_state_dict(state["successes"])
        self._load_extra_state(state)

    def _extra_state(self) -> dict[str, Any]:
        return {}

    def _load_extra_state(self, state: Mapping[str, Any]) -> None:
        pass


class NoveltyAlgorithm(Algorithm):
    """Novelty-driven algorithm: per-descriptor novelty of population + offspring against
    population + offspring + archive ``a``, ``n_a`` offspring archived per generation, survivors
    by :meth:`_select`.

    Args (besides :class:`Algorithm`'s): ``k`` nearest neighbours; ``n_a`` archive additions per
    generation; ``knn_backend`` "auto" | "kdtree" | "brute" (see :func:`e2r.core.novelty.novelty`);
    ``eligibility`` "qd_grasp" (default, the authors' qd_grasp code) | "morel" (Morel et al.'s NSMBS
    code): when each descriptor is defined (see :mod:`e2r.outcome`).
    Invalid rollouts have no eligible descriptor: they are neither scored, archived, nor selected
    (except by the refill fallback of :func:`e2r.core.selection.refill`).

    qd_grasp's variants (docs/fidelity.md; the defaults are the paper's):

    * ``archive_mode`` "random" (default: ``n_a`` offspring drawn uniformly, the paper's and
      Morel's NSMBS) | "novelty" (the ``n_a`` offspring most novel on the first descriptor,
      ``descriptor_names[0]``, as qd_grasp's ``NoveltyArchive.fill_novelty_based``; qd_grasp adds
      ``int(0.4 * pop)``, so ``n_a=40``);
    * ``archive_cap`` 0 (default: no cap) | c > 0: after an addition that brings the archive to c
      rows or more, a uniform random ``int(0.9 * rows)`` of them are kept (qd_grasp:
      ``ARCHIVE_LIMIT_SIZE = 25000``, ``ARCHIVE_DECREMENTAL_RATIO = 0.9``);
    * ``tournament`` 0.0 (default: multiBCSel over the whole pool without put-back, Morel's
      ``tournsize='max'``) | r > 0: qd_grasp's tournaments of ``int(r * pool)`` with put-back and a
      random fill (:func:`e2r.core.selection.multi_bc_tournament`; qd_grasp ``TOURNSIZE_RATIO = 0.15``);
      NS keeps its novelty truncation;
    * ``b1_bounds`` ``[]`` (default: b1 is the object's absolute position, unclipped) | six numbers
      ``[x_lo, x_hi, y_lo, y_hi, z_lo, z_hi]`` (world frame, m): b1 is clipped to that box before
      novelty (qd_grasp clips the final object offset (dx, dy, z) to
      ``[[-0.35, 0.35], [-0.15, 0.2], [-0.2, 0.5]]``: add the object's rest x, y to the x, y bounds).
    An individual with no other eligible point on a descriptor has novelty ``inf`` there.
    With the k-d tree backend the archive's trees are kept between generations
    (:class:`e2r.core.novelty.GrowingKnn`: new rows go to a small tree, the big one is rebuilt
    every few thousand rows), with the same bits as a tree rebuilt over population + archive at
    every generation; they are a cache, rebuilt from the archive after :meth:`load_state_dict`.
    """

    descriptor_names: ClassVar[tuple[str, ...]] = ()

    def __init__(
        self,
        genome_dim: int,
        *,
        seed: int | np.random.SeedSequence,
        k: int = 15,
        n_a: int = 10,
        knn_backend: str = "auto",
        eligibility: str = DEFAULT_ELIGIBILITY,
        archive_mode: str = "random",
        archive_cap: int = 0,
        tournament: float = 0.0,
        b1_bounds: list | tuple = (),
        **kwargs: Any,
    ) -> None:
        super().__init__(genome_dim, seed=seed, **kwargs)
        if int(k) < 1 or int(n_a) < 0 or knn_backend not in ("auto", "kdtree", "brute"):
            raise ValueError(f"need k >= 1, n_a >= 0, knn_backend auto|kdtree|brute; got {k}, {n_a}, {knn_backend!r}")
        if archive_mode not in ("random", "novelty"):
            raise ValueError(f"archive_mode must be 'random' or 'novelty', got {archive_mode!r}")
        if int(archive_cap) < 0 or not 0.0 <= float(tournament) <= 1.0:
            raise ValueError(f"need archive_cap >= 0 (0: no cap) and 0 <= tournament <= 1 (0: the whole pool), "
                             f"got {archive_cap}, {tournament}")
        if b1_bounds is None:
            b1_bounds = ()
        if len(b1_bounds):
            b = np.asarray(b1_bounds, np.float64)
            if b.shape != (6,) or not np.isfinite(b).all() or np.any(b[1::2] < b[0::2]):
                raise ValueError(f"b1_bounds must be [x_lo, x_hi, y_lo, y_hi, z_lo, z_hi] with lo <= hi, got {b1_bounds}")
        b1_bounds = [float(v) for v in b1_bounds]
        self.k, self.n_a, self.knn_backend = int(k), int(n_a), knn_backend
        self.eligibility = check_eligibility(eligibility)
        self.archive_mode, self.archive_cap, self.tournament = archive_mode, int(archive_cap), float(tournament)
        self.b1_bounds = b1_bounds
        self._archive = ArrayStore()
        self._archive_knn: dict[str, tuple[int, int, GrowingKnn]] = {}  # name -> (epoch, rows, index)
        self.reference_knn = False
        """True: rebuild a k-d tree over population + archive at every generation (the e2r 0.1
        code path, kept to test that the incremental one gives the same bits)."""

    @property
    def config(self) -> dict[str, Any]:
        return {**super().config, "k": self.k, "n_a": self.n_a, "knn_backend": self.knn_backend,
                "eligibility": self.eligibility, "archive_mode": self.archive_mode, "archive_cap": self.archive_cap,
                "tournament": self.tournament, "b1_bounds": list(self.b1_bounds)}

    LATER_PARAMS: ClassVar[dict[str, Any]] = {"archive_mode": "random", "archive_cap": 0, "tournament": 0.0,
                                              "b1_bounds": []}

    @property
    def archive(self) -> dict[str, np.ndarray]:
        """The novelty archive ``a``: descriptor name -> (n_archive, D) (NaN where ineligible)."""
        return {name: self._archive[name] for name in self._archive.names}

    def descriptors(self, outcomes: Outcomes) -> dict[str, np.ndarray]:
        """Descriptor name -> (n, D) float64, NaN rows where ineligible (default: ``descriptor_names``
        taken from ``outcomes``, masked by the :attr:`eligibility` convention)."""
        eligible = outcomes.eligible_under(self.eligibility)
        out = {}
        for name in self.descriptor_names:
            b = np.array(getattr(outcomes, name), np.float64)
            if name == "b1":
                b = self._clip_b1(b)
            b[~eligible[name]] = np.nan
            out[name] = b
        return out

    def _clip_b1(self, b1: np.ndarray) -> np.ndarray:
        """b1 (n, 3) clipped to :attr:`b1_bounds` (unchanged without bounds; NaN stays NaN)."""
        if not self.b1_bounds:
            return b1
        lo, hi = np.asarray(self.b1_bounds[0::2]), np.asarray(self.b1_bounds[1::2])
        return np.clip(b1, lo, hi)

    def _incremental_knn(self, dim: int) -> bool:
        """Whether descriptors of dimension ``dim`` go through the kept k-d trees (the k-d tree
        backend; the brute-force one has no tree to keep)."""
        kdtree = self.knn_backend == "kdtree" or (self.knn_backend == "auto" and dim <= KDTREE_MAX_DIM)
        return kdtree and not self.reference_knn

    def _archive_index(self, name: str, dim: int) -> GrowingKnn:
        """The kept k-d trees over the archive's eligible ``name`` rows, brought up to date."""
        epoch, rows, index = self._archive_knn.get(name, (-1, 0, None))
        if index is None or epoch != self._archive.epoch or rows > len(self._archive):
            rows, index = 0, GrowingKnn(dim)
        if rows < len(self._archive):
            new = np.asarray(self._archive[name][rows:], np.float64)
            index.extend(new[eligible_rows(new)])
        self._archive_knn[name] = (self._archive.epoch, len(self._archive), index)
        return index

    def _novelty(self, pool_desc: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Novelty of the pool rows against pool + archive (eligible rows only, see
        :func:`e2r.core.novelty.multi_novelty`)."""
        result: dict[str, np.ndarray] = {}
        for name, d in pool_desc.items():
            d = np.asarray(d, np.float64)
            if self._incremental_knn(d.shape[1]):
                ok = eligible_rows(d)
                index = self._archive_index(name, d.shape[1]) if len(self._archive) else GrowingKnn(d.shape[1])
                out = np.full(len(d), np.nan)
                out[ok] = growing_novelty(index, d[ok], np.arange(int(ok.sum())), self.k, extra=d[ok])
                result[name] = out
                continue
            ref = np.concatenate([d, self._archive[name]]) if len(self._archive) else d
            result.update(multi_novelty({name: d}, {name: ref}, self.k, self_index=True, backend=self.knn_backend))
        return result

    def _archive_choice(self, off_desc: Mapping[str, np.ndarray], off_nov: Mapping[str, np.ndarray]) -> np.ndarray:
        """Offspring rows to archive: ``n_a`` drawn uniformly among those with an eligible descriptor
        (``archive_mode`` "random"), or the ``n_a`` most novel on the first descriptor ("novelty";
        ties to the lower row; rows ineligible there are never taken)."""
        if self.archive_mode == "novelty":
            return np.sort(most_novel(off_nov[self.descriptor_names[0]], self.n_a))
        cand = np.nonzero(np.any([eligible_rows(d) for d in off_desc.values()], axis=0))[0]
        if len(cand) <= self.n_a:
            return cand
        return np.sort(self._rng["archive"].choice(cand, size=self.n_a, replace=False))

    def _select(self, novelty: Mapping[str, np.ndarray], n_pool: int) -> np.ndarray:
        """``mu`` pool indices: multiBCSel, refilled with copies (see :func:`refill`); with
        ``tournament`` > 0, qd_grasp's tournaments (:func:`multi_bc_tournament`)."""
        if self.tournament > 0:
            return multi_bc_tournament(novelty, self.mu, self.tournament, self._rng["selection"])
        picked = multi_bc_select(novelty, self.mu, self._rng["selection"])
        return refill(picked, self.mu, n_pool, self._rng["selection"])

    def _after_init(self) -> dict[str, Any]:
        info = super()._after_init()
        info["novelty"] = self._novelty(self.descriptors(self._pop_outcomes))
        return info

    def _update(self, genomes: np.ndarray, outcomes: Outcomes) -> dict[str, Any]:
        n_off = len(genomes)
        pool_g, pool_o = self._pool(genomes, outcomes)
        desc = self.descriptors(pool_o)
        nov = self._novelty(desc)
        off = slice(len(pool_g) - n_off, None)
        chosen = self._archive_choice({n: d[off] for n, d in desc.items()}, {n: v[off] for n, v in nov.items()})
        self._archive.append({name: d[off][chosen] for name, d in desc.items()})
        self._cap_archive()
        archived = np.zeros(n_off, bool)
        archived[chosen] = True
        survived = self._install(pool_g, pool_o, self._select(nov, len(pool_g)), n_off)
        return {"novelty": {n: v[off].copy() for n, v in nov.items()}, "survived": survived, "archived": archived}

    def _cap_archive(self) -> None:
        """``archive_cap`` > 0 and the archive holds that many rows or more: keep a uniform random
        ``int(0.9 * rows)`` of them, in their order (qd_grasp ``UnstructuredArchive.manage_archive_size``)."""
        n = len(self._archive)
        if self.archive_cap <= 0 or n < self.archive_cap:
            return
        keep = np.sort(self._rng["archive"].choice(n, size=int(n * 0.9), replace=False))
        kept = {name: np.array(self._archive[name][keep]) for name in self._archive.names}
        self._archive.clear()
        self._archive.append(kept)
        logger.debug("novelty archive capped: %d of %d rows kept", len(keep), n)

    def _extra_state(self) -> dict[str, Any]:
        return {"archive": self._archive.state_dict()}

    def _load_extra_state(self, state: Mapping[str, Any]) -> None:
        self._archive.load_state_dict(state["archive"])
        self._archive_knn = {}  # rebuilt from the archive at the next generation
