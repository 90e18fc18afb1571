"""Built-in robots and objects, registered by name.

``kuka_claw`` + ``pb_mug`` need nothing but the ``pybullet`` wheel (its ``pybullet_data``).
The scene follows the Kuka claw environment of NSMBS (gym-baxter-grabbing ``kuka_grasping.py``):
floor at z = -1 m, a 1.4 x 1.4 m table whose top is at z = -0.2 m, the robot base beside the table
and the object 0.6 m in front of the base.
"""

from __future__ import annotations

from e2r.errors import UnknownNameError
from e2r.specs import ObjectSpec, RobotSpec, SceneSpec

_KUKA_LIMITS = (2.96706, 2.0944, 2.96706, 2.0944, 2.96706, 2.0944, 3.05433)

KUKA_CLAW = RobotSpec(
    name="kuka_claw",
    description="Kuka iiwa 7-DoF arm + 2-finger claw gripper (pybullet_data kuka_iiwa/kuka_with_gripper2.sdf)",
    model="kuka_iiwa/kuka_with_gripper2.sdf",
    base_position=(-0.1, -0.5, -0.5),
    arm_joints=(0, 1, 2, 3, 4, 5, 6),
    arm_lower=tuple(-x for x in _KUKA_LIMITS),
    arm_upper=_KUKA_LIMITS,
    initial_arm=(0.0,) * 7,  # arm straight up, gripper 1.3 m above the table, far from the object
    arm_force=(300.0,) * 7,  # the model's effort limit
    arm_max_velocity=(1.0,) * 7,
    held_joints=((7, 0.0),),  # gripper_to_arm is a continuous wrist yaw, redundant with J6: held at 0
    ee_link=6,  # lbr_iiwa_link_7 (flange)
    gripper_joints=(8, 10, 11, 13),  # base_left, left tip, base_right, right tip
    gripper_open=(-0.5, -0.3, 0.5, 0.3),
    gripper_closed=(-0.05, 0.1, 0.05, -0.1),
    gripper_force=(10.0, 10.0, 10.0, 10.0),  # stronger squeezes pop the mug out of the claw
    gripper_max_velocity=2.0,
    closing_s=1.0,
    touch_links=(8, 9, 10, 11, 12, 13),
    # the flange overlaps the gripper base and the gripper links overlap each other by design;
    # link_5/link_7 overlap for |J5| > 1.93 rad only because PyBullet collides their convex hulls
    self_collision_ignore=((4, 6), (5, 7)) + tuple((a, b) for a in range(7, 14) for b in range(a + 1, 14)),
    link_friction=tuple((link, 1.0) for link in (8, 9, 10, 11, 12, 13)),
    episode_steps=500,
    sim_steps_per_control=4,
    scene=SceneSpec(),
)

PB_MUG = ObjectSpec(
    name="pb_mug",
    description="pybullet_data objects/mug.urdf, mass set to 0.2 kg (its URDF says 1 kg with a unit inertia)",
    model="objects/mug.urdf",
    mass=0.2,  # inertia: the AABB-derived one PyBullet computes, scaled to this mass
    lateral_friction=1.0,
    yaw=0.0,  # handle towards +y, away from the robot
)

ROBOTS: dict[str, RobotSpec] = {KUKA_CLAW.name: KUKA_CLAW}
OBJECTS: dict[str, ObjectSpec] = {PB_MUG.name: PB_MUG}
DEFAULT_ROBOT = KUKA_CLAW.name
DEFAULT_OBJECT = PB_MUG.name


def get_robot(name: str) -> RobotSpec:
    """The robot registered as ``name``; raises UnknownNameError listing the valid names."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise UnknownNameError(f"unknown robot {name!r}; available robots: {', '.join(sorted(ROBOTS))}") from None


def get_object(name: str) -> ObjectSpec:
    """The object registered as ``name``; raises UnknownNameError listing the valid names."""
    try:
        return OBJECTS[name]
    except KeyError:
        raise UnknownNameError(f"unknown object {name!r}; available objects: {', '.join(sorted(OBJECTS))}") from None


def register_robot(spec: RobotSpec) -> None:
    ROBOTS[spec.name] = spec


def register_object(spec: ObjectSpec) -> None:
    OBJECTS[spec.name] = spec
