"""The PyBullet world, under its historical name: ``e2r.sim.World`` is
:class:`e2r.physics.pybullet.PyBulletWorld`. The rollout's logic lives in
:mod:`e2r.physics.base`; the backends in :mod:`e2r.physics`."""

from __future__ import annotations

from e2r.physics.base import (SELF_COLLISION_DEPTH, SETTLE_MAX_SLIDE, SETTLE_MAX_TURN_DEG, PhysicsWorld, SceneInfo,
                              bare_stepping)
from e2r.physics.pybullet import PyBulletWorld

World = PyBulletWorld
"""The PyBullet world (the default backend)."""

__all__ = ["World", "PyBulletWorld", "PhysicsWorld", "SceneInfo", "bare_stepping", "SELF_COLLISION_DEPTH",
           "SETTLE_MAX_SLIDE", "SETTLE_MAX_TURN_DEG"]
