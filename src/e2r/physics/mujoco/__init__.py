"""MuJoCo backend: the same packs, read as PyBullet loads them, composed with ``mujoco.MjSpec``.

No hand-written MJCF: :func:`read_scene` loads the robot and the object into a throw-away PyBullet
DIRECT client exactly as :class:`e2r.physics.pybullet.PyBulletWorld` does (same flags, same
``changeDynamics``), and reads back every link: parent, joint type, axis, limits and damping, mass,
inertia diagonal and inertial frame, friction, and its collision shapes (type, size, mesh file and
scale, pose in the link's inertial frame). :func:`build_spec` turns that into an ``MjSpec``: one
MuJoCo body per PyBullet link, its frame at the link's inertial frame (so ``xpos`` is PyBullet's
link position and the object's ``xpos`` is b1), meshes from the same STL/OBJ files (an OBJ with
several ``o`` groups becomes one convex mesh per group, as PyBullet's compound of hulls), the
shapes PyBullet meshes itself (URDF cylinders) from PyBullet's own hull vertices.

Motors: PyBullet's position control is a velocity servo, ``v* = clip(0.1 (q* - q) / dt, +-v_max)``
reached by a constraint of bounded force. Here every actuated joint has a MuJoCo velocity actuator
(gain ``kv``, force range the pack's force, control range the pack's velocity limit) whose control
``(q* - q) / tau`` (``tau = 10 dt``, PyBullet's position gain 0.1) is recomputed every control step.
Self-collision: robot links do not collide with each other (as in PyBullet, which loads the robot
without self-collision): touching links pass through each other. Every monitored link pair (the
same pairs as PyBullet's) is an explicit MuJoCo contact pair of margin -1 m and gap 1.01 m: MuJoCo
detects its contacts closer than margin + gap = 1 cm and makes active only those deeper than the
margin, i.e. none; a rollout is invalid when one of them is deeper than 1 mm. (Up to physics
revision 2 the pairs had margin 0 and gap 1 cm, meant to keep them inactive; but MuJoCo's gap is a
band of inactive contacts *outside* the margin, so penetrating links were pushed apart,
frictionless, until the 1 mm that ends the rollout.) Contact settings: :class:`MuJoCoSettings`
(docs/mujoco.md).

Modules: :mod:`e2r.physics.mujoco.settings` (:class:`MuJoCoSettings`), :mod:`e2r.physics.mujoco.scene`
(:func:`read_scene`), :mod:`e2r.physics.mujoco.spec` (:func:`build_spec`) and
:mod:`e2r.physics.mujoco.world` (:class:`MuJoCoWorld`); their public names import from here.
"""

from e2r.physics.mujoco.scene import (
                                         Link,
                                         SceneModel,
                                         Shape,
                                         check_collision_meshes,
                                         read_obj_groups,
                                         read_scene,
)
from e2r.physics.mujoco.settings import (
                                         MESH_SUFFIXES,
                                         PAIR_GAP,
                                         PAIR_MARGIN,
                                         SETTINGS,
                                         MuJoCoSettings,
                                         mujoco_version,
)
from e2r.physics.mujoco.spec import OBJECT, PLANE, ROBOT, TABLE, TOUCH, build_spec
from e2r.physics.mujoco.world import MuJoCoWorld

__all__ = ["MESH_SUFFIXES", "OBJECT", "PAIR_GAP", "PAIR_MARGIN", "PLANE", "ROBOT", "SETTINGS", "TABLE", "TOUCH", "Link",
           "MuJoCoSettings", "MuJoCoWorld", "SceneModel", "Shape", "build_spec", "check_collision_meshes",
           "mujoco_version", "read_obj_groups", "read_scene"]
