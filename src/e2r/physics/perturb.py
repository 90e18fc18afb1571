"""Perturbing a rollout without rebuilding the world: a small, backend-neutral description.

A :class:`Perturbation` says what differs from the settled scene in one rollout. The world applies
it right after its restore (``World.evaluate(genomes, perturbations=...)``) and puts the settled
values back before the next rollout, so a perturbed rollout never leaks into the next one and a
rollout's outcome depends only on (genome, perturbation). Pure numpy: no simulator import here.

Fields (all optional; None or zero means "as in the settled scene"):

=================== ========== ===============================================================
field               unit       effect
=================== ========== ===============================================================
object_offset       m, (3,)    added to the object's settled position (world frame)
object_rotation     rad, (3,)  roll, pitch, yaw added to the object's settled Euler angles
lateral_friction    -          the object's lateral friction coefficient
rolling_friction    -          the object's rolling friction coefficient
spinning_friction   -          the object's spinning friction coefficient
mass_scale          -          the object's mass (and inertia) times this factor
joint_offset        rad, (a,)  added to the initial arm joint positions (``a`` arm joints)
arm_noise           rad, (a,)  std of Gaussian noise added to the arm position targets at every
                               control step of the episode (drawn from ``noise_seed``)
noise_seed          int        seed of that noise
=================== ========== ===============================================================

The perturbation actually applied is recorded in the outcome: :class:`PerturbedOutcomes` adds
``perturbation`` (n, :data:`RECORD_DIM`), laid out as :data:`RECORD_FIELDS` (NaN: unperturbed) and
``post_hold`` (n,) int8, the verdict of a test run after the hold (-1 none, see
:mod:`e2r.analysis.robustness`).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from e2r.errors import E2RError
from e2r.outcome import Outcomes, empty_outcomes

MAX_ARM = 8
"""Arm joints recorded per rollout (robots with more arm joints cannot be perturbed joint-wise)."""
RECORD_FIELDS: tuple[str, ...] = (
    ("dx", "dy", "dz", "droll", "dpitch", "dyaw", "lateral_friction", "rolling_friction", "spinning_friction",
     "mass", "noise_seed")
    + tuple(f"joint_offset_{j}" for j in range(MAX_ARM)) + tuple(f"arm_noise_{j}" for j in range(MAX_ARM)))
"""Columns of ``PerturbedOutcomes.perturbation``: the offsets, the object's friction coefficients
and mass (kg) in force during the rollout, the noise seed, the joint offsets and noise stds (rad)."""
RECORD_DIM = len(RECORD_FIELDS)


@dataclass(frozen=True)
class Perturbation:
    """What one rollout changes in the settled scene (see the module table)."""

    object_offset: tuple[float, float, float] | None = None
    object_rotation: tuple[float, float, float] | None = None
    lateral_friction: float | None = None
    rolling_friction: float | None = None
    spinning_friction: float | None = None
    mass_scale: float | None = None
    joint_offset: tuple[float, ...] | None = None
    arm_noise: tuple[float, ...] | None = None
    noise_seed: int = 0

    def __post_init__(self) -> None:
        for name in ("lateral_friction", "rolling_friction", "spinning_friction"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise E2RError(f"perturbation {name} must be a finite number >= 0, got {v}")
        if self.mass_scale is not None and not (np.isfinite(self.mass_scale) and self.mass_scale > 0):
            raise E2RError(f"perturbation mass_scale must be > 0, got {self.mass_scale}")
        for name, n in (("object_offset", 3), ("object_rotation", 3)):
            v = getattr(self, name)
            if v is not None and (len(v) != n or not np.all(np.isfinite(v))):
                raise E2RError(f"perturbation {name} must be {n} finite numbers, got {v}")
        for name in ("joint_offset", "arm_noise"):
            v = getattr(self, name)
            if v is not None and (len(v) > MAX_ARM or not np.all(np.isfinite(v))):
                raise E2RError(f"perturbation {name} must be at most {MAX_ARM} finite numbers, got {v}")

    @property
    def changes_dynamics(self) -> bool:
        """True when the object's friction or mass changes (the world must restore them afterwards)."""
        return any(getattr(self, n) is not None for n in
                   ("lateral_friction", "rolling_friction", "spinning_friction", "mass_scale"))

    def arm_noise_array(self, steps: int, n_arm: int) -> np.ndarray | None:
        """The (steps, n_arm) target noise (rad) of this rollout, or None without ``arm_noise``."""
        if self.arm_noise is None or not np.any(np.asarray(self.arm_noise)):
            return None
        sigma = np.zeros(n_arm)
        sigma[: len(self.arm_noise)] = self.arm_noise
        return np.random.default_rng(self.noise_seed).normal(0.0, 1.0, (steps, n_arm)) * sigma

    def to_dict(self) -> dict:
        """JSON-ready dict (None fields left out)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is not None:
                out[f.name] = [float(x) for x in v] if isinstance(v, tuple) else v
        return out

    def record(self, mass: float, lateral: float, rolling: float, spinning: float) -> np.ndarray:
        """The (RECORD_DIM,) row recording this perturbation, given the object's dynamics in force."""
        row = np.full(RECORD_DIM, np.nan)
        row[0:3] = self.object_offset if self.object_offset is not None else 0.0
        row[3:6] = self.object_rotation if self.object_rotation is not None else 0.0
        row[6:11] = (lateral, rolling, spinning, mass, float(self.noise_seed))
        if self.joint_offset is not None:
            row[11 : 11 + len(self.joint_offset)] = self.joint_offset
        if self.arm_noise is not None:
            row[11 + MAX_ARM : 11 + MAX_ARM + len(self.arm_noise)] = self.arm_noise
        return row


@dataclass
class PerturbedOutcomes(Outcomes):
    """:class:`e2r.outcome.Outcomes` of perturbed rollouts, plus what was applied.

    ``perturbation`` (n, RECORD_DIM) float64: see :data:`RECORD_FIELDS` (NaN row: unperturbed);
    ``post_hold`` (n,) int8: verdict of a test after the hold (-1: none was run).
    """

    perturbation: np.ndarray = None  # type: ignore[assignment]
    post_hold: np.ndarray = None  # type: ignore[assignment]


def empty_perturbed(n: int, episode_steps: int) -> PerturbedOutcomes:
    """PerturbedOutcomes of ``n`` rollouts, all invalid, NaN and unperturbed, to be filled in."""
    base = empty_outcomes(n, episode_steps)
    return PerturbedOutcomes(**{f.name: getattr(base, f.name) for f in fields(Outcomes)},
                             perturbation=np.full((n, RECORD_DIM), np.nan), post_hold=np.full(n, -1, np.int8))
