"""The simulated task: one rollout definition (:mod:`e2r.physics.base`) over PyBullet or MuJoCo.

* :mod:`e2r.physics.task`: ``make_task`` / ``GraspTask``: evaluate genome batches on a backend;
* :mod:`e2r.physics.controller`: genome -> joint targets (way-points, closing time, frozen arm);
* :mod:`e2r.physics.base`: the rollout's rules (success, descriptors, eligibility) over a small
  physics interface;
* :mod:`e2r.physics.pybullet`, :mod:`e2r.physics.mujoco`: the backends;
* :mod:`e2r.physics.perturb`: perturbations of a rollout (robustness trials).

:func:`make_world` builds the world of a backend by name. Simulators are imported only when their
backend is built.
"""

from __future__ import annotations

from e2r.errors import E2RError
from e2r.physics.base import PhysicsWorld, SceneInfo

BACKENDS = ("pybullet", "mujoco")
"""Backend names, as for ``--sim`` and ``sim = ...`` in a run's TOML; the first is the default."""
DEFAULT_BACKEND = BACKENDS[0]

PHYSICS_REVISION: dict[str, int] = {"pybullet": 2, "mujoco": 4}
"""Revision of e2r's own simulated system per backend (world building, reset, contact handling):
bumped by every deliberate change that can alter an outcome, recorded in config.json and
summary.json, and never mixed on resume. PyBullet 1: up to issue 13; 2: the reset's collision pass
runs twice, so that no contact state of earlier rollouts survives (rare outcomes move by ~1e-7 m).
MuJoCo 2: contact settings chosen by benchmarks/mujoco_contact_sweep.py (noslip 10 iterations,
robot-contact solref 0.0085 s, the pack's spinning friction as torsional friction; docs/mujoco.md).
MuJoCo 3: the self-collision pairs never push (margin -1 m, gap 1.01 m), so that touching robot
links pass through each other as in PyBullet (at revision 2, margin 0 and gap 1 cm, a penetrating
pair was an active frictionless contact until the 1 mm that makes a rollout invalid); detection is
unchanged. MuJoCo 4: a resting object sleeps (MuJoCo's mjENBL_SLEEP, tolerance 1e-3) until
something awake touches it, so its table contacts are not solved while the robot approaches (1.7-1.9x
less CPU per rollout); the settle runs without it and every restore wakes everything
(docs/mujoco.md). A run directory without the field was made at revision 1."""


def check_backend(name: str) -> str:
    """``name`` if it is a backend, else one E2RError naming the choices."""
    if name not in BACKENDS:
        raise E2RError(f"unknown physics backend {name!r}; choose one of {', '.join(BACKENDS)} (--sim NAME)")
    return name


def make_world(robot, obj, sim=None, backend: str = DEFAULT_BACKEND, **kw) -> PhysicsWorld:
    """The built, settled world of ``backend`` for ``robot`` (a RobotSpec) and ``obj`` (an ObjectSpec)."""
    check_backend(backend)
    if backend == "pybullet":
        from e2r.physics.pybullet import PyBulletWorld

        return PyBulletWorld(robot, obj, sim, **kw)
    from e2r.physics.mujoco import MuJoCoWorld

    return MuJoCoWorld(robot, obj, sim, **kw)


__all__ = ["BACKENDS", "DEFAULT_BACKEND", "PHYSICS_REVISION", "PhysicsWorld", "SceneInfo", "check_backend", "make_world"]
