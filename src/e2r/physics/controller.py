"""The paper's open-loop policy: genome -> joint-space plan. Pure numpy (no simulator import).

Genome layout, ``d = 3 * n_arm + 1`` genes in [-1, 1]::

    [ w1 (n_arm) | w2 (n_arm) | w3 (n_arm) | c ]

or, for a robot with closing primitives switched on (``RobotSpec.use_grasp_primitive``), one more
gene ``p`` that picks the primitive, ``floor((p + 1) / 2 * n_primitives)``::

    [ w1 (n_arm) | w2 (n_arm) | w3 (n_arm) | c | p ]

Each way-point gene maps linearly onto its joint's limits, ``q = lo + (g + 1) / 2 * (hi - lo)``;
``c`` maps onto the trajectory step at which the gripper starts closing. Genes outside [-1, 1] are
clipped (never wrapped).

Time: an episode has ``T`` control steps. The trajectory clock runs over ``S + 1`` samples,
``S = T - 1 - C`` where ``C`` is the closing duration in control steps. The reference is the cubic
polynomial through ``(0, q0), (S/3, w1), (2S/3, w2), (S, w3)``, clipped to the joint limits. At the
closing step ``t_c`` the arm is frozen where it is (the simulator reads the measured joints) and the
clock stops for ``C`` steps while the gripper closes at constant speed; then the clock resumes, so
that ``w2`` and ``w3`` can lift and verify, and the episode ends exactly on ``w3``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from e2r.errors import GenomeError
from e2r.assets.specs import RobotSpec, SimConfig


def lagrange_basis(knots: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(len(x), len(knots)) matrix B so that ``B @ values`` is the interpolating polynomial at ``x``."""
    knots = np.asarray(knots, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    basis = np.ones((x.size, knots.size))
    for j, kj in enumerate(knots):
        for m, km in enumerate(knots):
            if m != j:
                basis[:, j] *= (x - km) / (kj - km)
    return basis


@dataclass(frozen=True)
class Plan:
    """What one genome asks the robot to do, per control step ``t`` in ``0..T-1``.

    ``arm``: (T, n_arm) joint targets in radians, NaN while frozen (hold the measured joints).
    ``grip``: (T,) closure fraction in [0, 1] (0 = open, 1 = closed).
    ``t_close``: control step at which closing starts.
    ``primitive``: index of the closing primitive (-1: the robot has no primitive gene).
    """

    arm: np.ndarray
    grip: np.ndarray
    t_close: int
    primitive: int = -1


class WaypointController:
    """Maps genomes to plans for one robot. Built from limits and timing only; no simulator."""

    def __init__(
        self,
        lower: np.ndarray,
        upper: np.ndarray,
        initial: np.ndarray,
        episode_steps: int,
        closing_steps: int,
        n_primitives: int = 0,
        half_way: float = 0.5,
    ) -> None:
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.initial = np.asarray(initial, dtype=np.float64)
        self.n_arm = self.lower.size
        self.T = int(episode_steps)
        self.C = int(closing_steps)
        self.S = self.T - 1 - self.C
        if self.C < 1 or self.S < 3:
            raise ValueError(f"episode of {self.T} steps too short for closing over {self.C} steps")
        if not 0.0 <= half_way < 1.0:
            raise ValueError(f"half_way must be in [0, 1), got {half_way}")
        self.half_step = int(self.T * float(half_way))
        """Control step at which b4, b5 are recorded (``T // 2`` by default: the paper's T/2)."""
        self.n_primitives = int(n_primitives)
        self.genome_dim = 3 * self.n_arm + 1 + (1 if self.n_primitives else 0)
        knots = np.array([0.0, self.S / 3.0, 2.0 * self.S / 3.0, float(self.S)])
        self._basis = lagrange_basis(knots, np.arange(self.S + 1, dtype=np.float64))  # (S+1, 4)

    # --- genome checks and decoding -------------------------------------------------------------
    def check(self, genomes: np.ndarray) -> np.ndarray:
        """Validate a batch; return it as a (n, d) float64 array, clipped to [-1, 1]."""
        g = np.asarray(genomes, dtype=np.float64)
        if g.ndim == 1:
            g = g[None, :]
        if g.ndim != 2 or g.shape[1] != self.genome_dim:
            raise GenomeError(
                f"genomes must have shape (n, {self.genome_dim}) "
                f"(3 way-points x {self.n_arm} joints + 1 closure gene"
                f"{' + 1 primitive gene' if self.n_primitives else ''}), got {np.shape(genomes)}"
            )
        if not np.all(np.isfinite(g)):
            bad = np.unique(np.nonzero(~np.isfinite(g))[0])
            raise GenomeError(
                f"genomes must be finite; rows {bad[:10].tolist()} hold NaN or inf "
                f"(expected shape (n, {self.genome_dim}) with values in [-1, 1])"
            )
        return np.clip(g, -1.0, 1.0)

    def waypoints(self, genome: np.ndarray) -> np.ndarray:
        """(3, n_arm) joint way-points in radians for one clipped genome."""
        w = np.clip(genome[: 3 * self.n_arm], -1.0, 1.0).reshape(3, self.n_arm)
        return self.lower + (w + 1.0) * 0.5 * (self.upper - self.lower)

    def closing_step(self, genome: np.ndarray) -> int:
        """Control step in ``0..S`` at which the gripper starts closing."""
        c = float(np.clip(genome[3 * self.n_arm], -1.0, 1.0))
        return int(round((c + 1.0) * 0.5 * self.S))

    def primitive(self, genome: np.ndarray) -> int:
        """Closing primitive in ``0..n_primitives-1`` chosen by the last gene (-1 without primitives)."""
        if not self.n_primitives:
            return -1
        p = float(np.clip(genome[3 * self.n_arm + 1], -1.0, 1.0))
        return min(int(np.floor((p + 1.0) * 0.5 * self.n_primitives)), self.n_primitives - 1)

    def reference(self, genome: np.ndarray) -> np.ndarray:
        """(S + 1, n_arm) reference trajectory on the trajectory clock, clipped to joint limits."""
        points = np.vstack([self.initial[None, :], self.waypoints(genome)])  # (4, n_arm)
        return np.clip(self._basis @ points, self.lower, self.upper)

    def plan(self, genome: np.ndarray) -> Plan:
        """Per-control-step arm targets (NaN = frozen) and gripper closure fraction."""
        ref = self.reference(genome)
        tc = self.closing_step(genome)
        T, C = self.T, self.C
        arm = np.empty((T, self.n_arm))
        arm[:tc] = ref[:tc]
        arm[tc : tc + C] = np.nan
        arm[tc + C :] = ref[tc : T - C]
        grip = np.zeros(T)
        grip[tc : tc + C] = np.arange(1, C + 1) / C
        grip[tc + C :] = 1.0
        return Plan(arm=arm, grip=grip, t_close=tc, primitive=self.primitive(genome))

    # --- inverse map, for hand-made genomes -----------------------------------------------------
    def encode(self, waypoints: np.ndarray, t_close: int, primitive: int | None = None) -> np.ndarray:
        """Genome whose way-points are ``waypoints`` (3, n_arm) radians and closing step ``t_close``
        (and closing primitive ``primitive``, required when the robot has a primitive gene)."""
        w = np.asarray(waypoints, dtype=np.float64).reshape(3, self.n_arm)
        genes = 2.0 * (w - self.lower) / (self.upper - self.lower) - 1.0
        c = 2.0 * t_close / self.S - 1.0
        extra: list[float] = []
        if self.n_primitives:
            if primitive is None or not 0 <= primitive < self.n_primitives:
                raise ValueError(f"primitive must be in 0..{self.n_primitives - 1}, got {primitive}")
            extra = [2.0 * (primitive + 0.5) / self.n_primitives - 1.0]  # centre of its gene interval
        return np.clip(np.concatenate([genes.ravel(), [c], extra]), -1.0, 1.0)


def controller_for(robot: RobotSpec, sim: SimConfig) -> WaypointController:
    """The genome decoder for ``robot`` under ``sim``'s time step (closing time rounded to control steps)."""
    control_dt = sim.time_step * robot.sim_steps_per_control
    closing_steps = max(1, int(round(robot.closing_s / control_dt)))
    return WaypointController(robot.arm_lower, robot.arm_upper, robot.initial_arm, robot.episode_steps, closing_steps,
                              n_primitives=robot.n_primitives, half_way=sim.half_way)
