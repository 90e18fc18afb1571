"""Re-run a stored grasp and record what a robot (or a learning pipeline) needs, step by step.

A grasp's *command* is what the open-loop controller sends at every control step ``t = 0..T-1``
(and during the 1 s hold that checks the grasp, ``t = T..T+H-1``): the arm joint-position targets
(rad) and the gripper closure fraction (0 open .. 1 closed) with its joint-position targets. While
the gripper closes the arm holds the joint positions measured when closing starts; during the hold
it holds those measured at ``T``. Command ``t`` is sent at ``t * control_period`` seconds.

The *measured* trajectory has one state more than the command: state ``s`` is the scene after ``s``
control steps (state 0 is the restored scene before the first command), read between control steps
without changing the physics (the same hook as ``e2r replay``), so the rollout is the one the run
evaluated, on the run's own backend. Joint positions and velocities and the object's pose are the
backend's state; the end-effector and link frames are the forward kinematics of those joints in a
PyBullet world of the same scene (the world itself on PyBullet; for MuJoCo a PyBullet world that is
never stepped, its joints and object set to MuJoCo's at every state, as ``e2r replay`` draws it).
Contact flags are the backend's own, from its last collision detection.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

CONTACT_FLAGS = ("touch", "robot_object", "robot_table", "object_table")
"""Per-state contact flags: a gripper touch link touches the object; any robot link touches the
object; the robot touches the table; the object touches the table."""


@dataclass
class GraspRecording:
    """One re-run grasp. ``n`` commands, ``n + 1`` measured states; units: s, rad, m, (x, y, z, w)."""

    index: int
    """Position of the grasp in the repertoire."""
    command_time: np.ndarray  # (n,) s
    arm_command: np.ndarray  # (n, n_arm) rad
    gripper_fraction: np.ndarray  # (n,) 0..1
    gripper_command: np.ndarray  # (n, n_grip) rad (or m for prismatic joints)
    state_time: np.ndarray  # (n + 1,) s
    arm_position: np.ndarray  # (n + 1, n_arm) rad
    arm_velocity: np.ndarray  # (n + 1, n_arm) rad/s
    gripper_position: np.ndarray  # (n + 1, n_grip)
    ee_pose: np.ndarray  # (n + 1, 7) end-effector link frame: x, y, z (m), qx, qy, qz, qw
    object_pose: np.ndarray  # (n + 1, 7) object base (centre of mass) frame
    contacts: np.ndarray  # (n + 1, 4) bool, columns CONTACT_FLAGS
    episode_steps: int
    """T: control steps before the hold (commands after that are the hold)."""
    t_close: int
    t_touch: int
    success: bool
    stored_t_touch: int
    images: np.ndarray | None = None  # (n + 1, H, W, 3) uint8, or None
    link_poses: np.ndarray | None = None  # (n_frames, n_links + 1, 7) link frames (base first) every `every` states
    extra: dict = field(default_factory=dict)

    @property
    def reproduced(self) -> bool:
        """The re-run succeeded with the stored first-touch step."""
        return bool(self.success and self.t_touch == self.stored_t_touch)

    def __len__(self) -> int:
        return len(self.command_time)


def drawing_world(world):
    """The PyBullet world that draws (and names the joints of) ``world``: ``world`` itself on
    PyBullet, else a new PyBullet world of the same scene, which the caller closes."""
    if getattr(world, "backend", "pybullet") == "pybullet":
        return world
    from e2r.physics.pybullet import PyBulletWorld as World

    return World(world.robot_spec, world.object_spec, world.sim)


def joint_names(world) -> dict:
    """Names and kinds of the robot's arm and gripper joints, from the model file (``world``: a
    PyBullet world, see :func:`drawing_world`)."""
    from e2r._pybullet import pb

    r = world.robot_spec
    kinds = {pb.JOINT_REVOLUTE: "revolute", pb.JOINT_PRISMATIC: "prismatic"}

    def info(j):
        ji = pb.getJointInfo(world.robot, j, physicsClientId=world.cid)
        return ji[1].decode(), kinds.get(ji[2], "other")

    arm = [info(j) for j in r.arm_joints]
    grip = [info(j) for j in r.gripper_joints]
    ee = pb.getJointInfo(world.robot, r.ee_link, physicsClientId=world.cid)[12].decode()
    return {
        "arm_joints": [a for a, _ in arm],
        "arm_units": ["rad" if k == "revolute" else "m" for _, k in arm],
        "gripper_joints": [g for g, _ in grip],
        "gripper_units": ["rad" if k == "revolute" else "m" for _, k in grip],
        "ee_link": ee,
    }


def link_frames(world) -> np.ndarray:
    """(n_links + 1, 7) world frames of the robot's base and links (URDF link frames, not inertial)."""
    from e2r._pybullet import pb

    c, body = world.cid, world.robot
    com = pb.getBasePositionAndOrientation(body, physicsClientId=c)
    local = pb.getDynamicsInfo(body, -1, physicsClientId=c)[3:5]
    inv = pb.invertTransform(local[0], local[1])
    base = pb.multiplyTransforms(com[0], com[1], inv[0], inv[1])
    rows = [tuple(base[0]) + tuple(base[1])]
    n = pb.getNumJoints(body, physicsClientId=c)
    for ls in pb.getLinkStates(body, list(range(n)), computeForwardKinematics=True, physicsClientId=c):
        rows.append(tuple(ls[4]) + tuple(ls[5]))
    return np.asarray(rows, np.float64)


def record_grasp(world, genome: np.ndarray, index: int = 0, stored_t_touch: int = -1,
                 camera=None, links_every: int = 0, view=None) -> GraspRecording:
    """Re-run ``genome`` in ``world`` (an :class:`e2r.physics.PhysicsWorld` of either backend) and
    record command and measurements.

    ``view``: the PyBullet world that draws ``world`` (:func:`drawing_world`; required unless
    ``world`` is a PyBullet world, which draws itself). ``camera``: an object with
    ``frame() -> (H, W, 3) uint8`` looking at ``view`` (e.g. :class:`e2r.export.replay._Camera`) to take an
    image at every state. ``links_every``: also keep every link frame every that many states (0:
    never), for animating the robot.
    """
    from e2r._pybullet import pb

    if view is None:
        if getattr(world, "backend", "pybullet") != "pybullet":
            raise ValueError("record_grasp of a non-PyBullet world needs view=drawing_world(world)")
        view = world
    mirror = None if view is world else world.mirror_into
    r = world.robot_spec
    ctl = world.controller
    g = ctl.check(genome)[0]
    plan = ctl.plan(g)
    T, k = ctl.T, r.sim_steps_per_control
    dt = world.sim.time_step
    arm_ids, grip_ids = list(r.arm_joints), list(r.gripper_joints)
    hold_steps = int(round(r.success.hold_s / dt))

    states: list[tuple] = []
    phys: list[int] = []
    images: list[np.ndarray] = []
    links: list[np.ndarray] = []

    def read(physics_steps: int) -> None:
        if mirror is not None:
            mirror(view)
        q, qd = world.joint_states()
        ls = pb.getLinkState(view.robot, r.ee_link, computeForwardKinematics=True, physicsClientId=view.cid)
        op = world.object_pose()
        states.append((q, qd, tuple(ls[4]) + tuple(ls[5]), tuple(op[0]) + tuple(op[1]), world.contact_flags()))
        phys.append(physics_steps)
        if camera is not None:
            images.append(camera.frame())
        if links_every and (len(states) - 1) % links_every == 0:
            links.append(link_frames(view))

    def on_step(t: int) -> None:
        read((t + 1) * k if t < T else T * k + min((t - T + 1) * k, hold_steps))

    world.reset()  # the rollout restores the same state first: state 0 is the scene it starts from
    read(0)
    out = world.rollout_one(g, on_step=on_step)
    if links_every and (len(states) - 1) % links_every != 0:
        links.append(link_frames(view))  # the last state (mirrored by its read)
    n_arm = len(arm_ids)
    q = np.array([s[0] for s in states], np.float64)
    n = len(states) - 1  # commands sent
    arm_cmd = np.full((n, n_arm), np.nan)
    m = min(n, T)
    arm_cmd[:m] = plan.arm[:m]
    frozen = np.isnan(arm_cmd[:m, 0])
    if frozen.any():  # the arm holds the joints measured when closing starts (before command t_close)
        arm_cmd[:m][frozen] = q[plan.t_close, :n_arm]
    if n > T:  # the hold: the joints measured at T
        arm_cmd[T:] = q[T, :n_arm]
    frac = np.ones(n)
    frac[:m] = plan.grip[:m]
    g_open = np.array(r.gripper_open, np.float64)
    g_closed = np.array(r.gripper_closed, np.float64)
    if plan.primitive >= 0:
        keep = set(r.grasp_primitives[plan.primitive])
        g_closed = np.array([o if j in keep else cl for j, o, cl in zip(grip_ids, g_open, g_closed)])
    grip_cmd = g_open[None, :] + frac[:, None] * (g_closed - g_open)[None, :]
    control_dt = dt * k
    return GraspRecording(
        index=int(index),
        command_time=np.arange(n) * control_dt,
        arm_command=arm_cmd,
        gripper_fraction=frac,
        gripper_command=grip_cmd,
        state_time=np.asarray(phys, np.float64) * dt,
        arm_position=q[:, :n_arm],
        arm_velocity=np.array([s[1] for s in states], np.float64)[:, :n_arm],
        gripper_position=q[:, n_arm:],
        ee_pose=np.array([s[2] for s in states], np.float64),
        object_pose=np.array([s[3] for s in states], np.float64),
        contacts=np.array([s[4] for s in states], bool),
        episode_steps=T,
        t_close=int(plan.t_close),
        t_touch=int(out.t_touch[0]),
        success=bool(out.success[0]),
        stored_t_touch=int(stored_t_touch),
        images=np.stack(images) if images else None,
        link_poses=np.stack(links) if links else None,
    )
