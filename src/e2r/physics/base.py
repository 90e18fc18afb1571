"""The rollout's logic, once, over a small physics interface that every backend implements.

A backend (:mod:`e2r.physics.pybullet`, :mod:`e2r.physics.mujoco`) builds and settles the scene
(floor, table, object, robot) and answers a few questions about it: the primitives of
:class:`PhysicsWorld` marked "backend". :class:`PhysicsWorld` holds everything else: the
controller stepping, the freeze at closing, first touch, descriptors b1..b5, the contact point in
the object frame, table contact, lift, the self-collision invalidation, the success test with its
hold, and the eligibility (from :mod:`e2r.outcome`). Pure numpy: no simulator import here.
"""

from __future__ import annotations

import contextlib
import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from e2r.physics.controller import controller_for
from e2r.errors import AssetError, E2RError
from e2r.outcome import Outcomes, apply_eligibility, canonical_quaternion, empty_outcomes
from e2r.physics.perturb import Perturbation, empty_perturbed
from e2r.assets.specs import ObjectSpec, RobotSpec, SimConfig

SELF_COLLISION_DEPTH = 1e-3
"""m: robot link pairs penetrating deeper than this count as a self-collision."""
SUCCESS_RULE = 2
"""Revision of the success rule, recorded beside the physics revision in config.json and
summary.json and never mixed on resume or in a campaign. 1 (up to issue 26): the object touches a
touch link, neither table nor floor, and is 2 cm up, at T and after the hold. 2: also, every robot
link it touches is a hand link (:func:`hand_links`), so that an object resting on the pedestal or
an arm link while a finger touches it is not a grasp. A run directory without the field: 1."""
SETTLE_MAX_SLIDE = 0.02
"""m: an object whose centre moves farther than this horizontally while settling is refused."""
SETTLE_MAX_TURN_DEG = 20.0
"""Degrees: an object that turns more than this while settling (it tipped over) is refused."""


@dataclass(frozen=True)
class SceneInfo:
    """Facts measured once when the world is built (metres, world frame)."""

    rest_position: tuple[float, float, float]
    rest_orientation: tuple[float, float, float, float]
    settle_drift: float
    """m: distance between the spawn pose and the settled pose of the object's centre."""
    settle_speed: float
    table_top_z: float


def hand_links(parents: dict[int, int], last_arm_joint: int, extra: tuple[int, ...] = ()) -> frozenset[int]:
    """The links that move with the end effector: the child link of the last arm joint (PyBullet
    numbers a link as its parent joint, so it is link ``last_arm_joint``), every descendant of it
    (``parents``: link -> parent link, -1 the base), and the pack's ``success.hand_links``
    (``extra``). Only these may touch a held object (:meth:`PhysicsWorld.held`)."""
    hand = {int(last_arm_joint)} | {int(j) for j in extra}
    grew = True
    while grew:
        grew = False
        for child, parent in parents.items():
            if parent in hand and child not in hand:
                hand.add(int(child))
                grew = True
    return frozenset(hand)


def monitored_pairs(parents: dict[int, int], n_links: int, ignore: set[tuple[int, int]]) -> list[tuple[int, int]]:
    """Robot link pairs (a, b), a < b, checked for self-collision, in query order: every pair of
    links ``-1..n_links-1`` (-1: the base) but parent-child pairs (``parents[b] == a``) and ``ignore``."""
    pairs = []
    for a in range(-1, n_links):
        for b in range(a + 1, n_links):
            if parents.get(b) == a or (a, b) in ignore:
                continue
            pairs.append((a, b))
    return pairs


class PhysicsWorld(ABC):
    """A built, settled scene for ``robot`` and ``obj`` that runs rollouts.

    Subclasses implement the backend primitives; :meth:`evaluate` and :meth:`rollout_one` are the
    one definition of a rollout. Joint values are in the spec's order (``arm_joints``,
    ``gripper_joints``), radians or metres; positions in metres (world frame); quaternions
    (x, y, z, w).
    """

    backend: str = ""
    """Backend name, as for ``--sim``."""
    hand: frozenset[int] = frozenset()
    """The hand links (:func:`hand_links`), set by the backend when it builds the robot."""

    def __init__(self, robot: RobotSpec, obj: ObjectSpec, sim: SimConfig | None = None) -> None:
        self.robot_spec = robot = robot.for_object(obj.name)
        self.object_spec = obj
        self.sim = sim or SimConfig()
        self.controller = controller_for(robot, self.sim)
        self._g_open = np.array(robot.gripper_open)
        self._g_closed = np.array(robot.gripper_closed)
        # closed targets per closing primitive: the primitive's open joints keep their open target
        self._g_closed_by_primitive = np.array(
            [[o if j in set(prim) else cl for j, o, cl in zip(robot.gripper_joints, robot.gripper_open,
                                                             robot.gripper_closed)]
             for prim in robot.grasp_primitives]).reshape(len(robot.grasp_primitives), len(robot.gripper_joints))
        self._g_target_closed = self._g_closed
        self._hold_steps = int(round(robot.success.hold_s / self.sim.time_step))
        self._control_dt = self.sim.time_step * robot.sim_steps_per_control
        self.info: SceneInfo | None = None
        self._rest_z = 0.0

    # ------------------------------------------------------------------------------------------
    # backend primitives
    @abstractmethod
    def restore(self) -> None:
        """Backend: put the scene back in its settled state, with the initial motor targets
        (arm ``initial_arm``, gripper open, held joints) in force."""

    @abstractmethod
    def set_arm_targets(self, q: np.ndarray) -> None:
        """Backend: position targets (n_arm,) for the arm joints, with the spec's force and velocity limits."""

    @abstractmethod
    def set_gripper_targets(self, q: np.ndarray) -> None:
        """Backend: position targets (n_gripper,) for the gripper joints."""

    @abstractmethod
    def step(self, n: int) -> None:
        """Backend: advance ``n`` physics steps of ``sim.time_step`` seconds."""

    @abstractmethod
    def arm_positions(self) -> np.ndarray:
        """Backend: measured arm joint positions (n_arm,)."""

    @abstractmethod
    def ee_pose(self) -> tuple:
        """Backend: world position (3,) and orientation (4,) of the end-effector link frame."""

    def ee_position(self):
        """World position (3,) of the end-effector link frame (backends may answer it faster)."""
        return self.ee_pose()[0]

    @abstractmethod
    def object_position(self) -> tuple:
        """Backend: world position (3,) of the object's centre of mass."""

    @abstractmethod
    def touch_point(self):
        """Backend: the world point (3,) on the object of a contact between a touch link and the
        object (the first one the backend reports), or None."""

    @abstractmethod
    def to_object_frame(self, point_world) -> np.ndarray:
        """Backend: a world point (3,) in the object's model frame (m)."""

    @abstractmethod
    def object_robot_links(self) -> frozenset[int]:
        """Backend: the robot links (PyBullet link indices, -1 the base) in contact with the object now."""

    @abstractmethod
    def object_supported(self) -> bool:
        """Backend: the object touches the table or the floor."""

    @abstractmethod
    def object_on_table(self) -> bool:
        """Backend: the object touches the table."""

    @abstractmethod
    def robot_table_contact(self) -> bool:
        """Backend: the robot touches the table."""

    @abstractmethod
    def self_collision(self) -> bool:
        """Backend: two monitored robot links (parent-child and ignored pairs excluded) penetrate
        deeper than :data:`SELF_COLLISION_DEPTH`."""

    @abstractmethod
    def apply_perturbation(self, p: Perturbation) -> None:
        """Backend: change the restored scene as ``p`` says (object pose and dynamics, initial arm
        joints; :mod:`e2r.physics.perturb`); the next :meth:`restore` puts the settled values back."""

    @abstractmethod
    def object_dynamics(self) -> tuple[float, float, float, float]:
        """Backend: the object's (mass kg, lateral, rolling, spinning friction) in force now."""

    @abstractmethod
    def step_with_object_force(self, force, n: int) -> None:
        """Backend: advance ``n`` physics steps with the world-frame force ``force`` (3,) N on the
        object's centre of mass at every step."""

    @abstractmethod
    def close(self) -> None:
        """Backend: release the simulator."""

    # read-outs for recording a grasp (export, view); the rollout itself never calls them
    @abstractmethod
    def joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        """Backend: positions and velocities (n_arm + n_gripper,) of the arm joints, then the gripper
        joints (rad and rad/s; m and m/s for prismatic joints)."""

    @abstractmethod
    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Backend: world position (3,) m and orientation (x, y, z, w) of the object's centre-of-mass frame."""

    @abstractmethod
    def contact_flags(self) -> tuple[bool, bool, bool, bool]:
        """Backend: (a touch link touches the object, any robot link touches the object, the robot
        touches the table, the object touches the table) in the current state."""

    # read-outs for the grasp audit (e2r audit); the rollout itself never calls them
    @abstractmethod
    def object_contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Backend: the robot-object contacts now: robot link (m,) int, penetration depth (m,) m
        (positive when the surfaces overlap), and the contact force on the object (m, 3) N, world
        frame (normal and friction)."""

    @abstractmethod
    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        """Backend: the object's linear (3,) m/s and angular (3,) rad/s velocity, world frame."""

    @abstractmethod
    def self_collision_links(self) -> list[tuple[int, int]]:
        """Backend: the monitored robot link pairs (a, b) penetrating deeper than
        :data:`SELF_COLLISION_DEPTH` now (what :meth:`self_collision` tests), in the backend's order."""

    def awake(self):
        """A context in which nothing sleeps (a backend that lets still bodies sleep wakes them and
        keeps them awake), so that what is read is computed at every step; the rollout itself never
        enters it. Default: nothing sleeps anyway."""
        return contextlib.nullcontext()

    def version(self) -> str:
        """Backend name and version, e.g. ``"pybullet 3.2.7"``."""
        return self.backend

    # ------------------------------------------------------------------------------------------
    # the settled scene
    def _accept_settled(self, pos, orn, speed: float, on_table: bool, robot_contact: bool, spawn_pos, spawn_orn) -> None:
        """Check the scene after settling (object at ``pos`` (3,) / ``orn`` (4,) moving at ``speed``
        m/s, touching the table or not, robot touching the object or the table or not; spawned at
        ``spawn_pos`` / ``spawn_orn``): one AssetError naming the fix, else record :attr:`info`."""
        name, rname = self.object_spec.name, self.robot_spec.name
        if not on_table:
            raise AssetError(f"object {name!r} does not rest on the table of robot {rname!r} after settling (now at "
                             f"{np.round(pos, 3).tolist()}); check the robot's scene 'object_xy' (or its 'per_object' "
                             "entry) and the object's 'spawn_height'")
        if speed > self.sim.rest_speed:
            raise AssetError(f"object {name!r} does not come to rest on the table (speed {speed:.3g} m/s after "
                             f"{self.sim.settle_s} s; it rolls or rocks); give it a stable resting pose (re-origin "
                             "its model on a flat face, or re-import the mesh with 'e2r assets import-object', which "
                             "finds one) and check its mass, inertia and collision mesh")
        slide = float(np.linalg.norm(np.array(pos[:2]) - np.asarray(spawn_pos)[:2]))
        turn = np.degrees(2.0 * np.arccos(min(1.0, abs(float(np.dot(orn, spawn_orn))))))
        if slide > SETTLE_MAX_SLIDE or turn > SETTLE_MAX_TURN_DEG:
            raise AssetError(f"object {name!r} does not stay where it is spawned while settling: it moved "
                             f"{100 * slide:.1f} cm and turned {turn:.0f} deg (it tips over, rolls or slides); give "
                             "its model a stable resting pose: frame on a flat face below the centre of mass, z up "
                             "('e2r assets import-object' finds one)")
        if robot_contact:
            raise AssetError(f"robot {rname!r} touches the object {name!r} or the table in its initial configuration; "
                             "check its 'initial_arm', 'base_position' and the scene")
        self.info = SceneInfo(
            rest_position=tuple(float(x) for x in pos),
            rest_orientation=tuple(float(x) for x in orn),
            settle_drift=float(np.linalg.norm(np.array(pos) - np.asarray(spawn_pos))),
            settle_speed=float(speed),
            table_top_z=self.robot_spec.scene.top_z,
        )
        self._rest_z = pos[2]

    # ------------------------------------------------------------------------------------------
    # the rollout
    def reset(self, perturbation: Perturbation | None = None) -> None:
        """Restore the settled scene with the initial targets (every rollout starts here), then
        apply ``perturbation``."""
        self.restore()
        if perturbation is not None:
            self.apply_perturbation(perturbation)

    def gripper_targets(self, frac: float) -> np.ndarray:
        """Gripper joint targets (n_gripper,) at closure fraction ``frac`` in [0, 1] of this rollout's primitive."""
        return self._g_open + frac * (self._g_target_closed - self._g_open)

    def lift(self) -> float:
        """m: the height of the object's centre above its resting height now."""
        return float(self.object_position()[2] - self._rest_z)

    def lifted(self) -> bool:
        """The object's centre is at least the pack's ``success.lift_height`` above its resting height."""
        return self.lift() >= self.robot_spec.success.lift_height

    def held(self) -> bool:
        """The object is held by the hand (success rule revision 2, :data:`SUCCESS_RULE`): it touches
        neither table nor floor, it is lifted (:meth:`lifted`), every robot link it touches is a
        hand link (:func:`hand_links`: not the base, the pedestal or an arm link), and one of them is
        a touch link."""
        if self.object_supported() or not self.lifted():
            return False
        links = self.object_robot_links()
        return bool(links) and links <= self.hand and not links.isdisjoint(self.robot_spec.touch_links)


    def evaluate(self, genomes: np.ndarray, perturbations: list[Perturbation | None] | None = None) -> Outcomes:
        """Roll out a (n, d) batch of genomes; see :class:`e2r.outcome.Outcomes`.

        ``perturbations`` (one per genome, None entries allowed): each rollout is perturbed after the
        restore (:mod:`e2r.physics.perturb`) and the result is a :class:`e2r.physics.perturb.PerturbedOutcomes`
        recording what was applied.
        """
        g = self.controller.check(genomes)
        if perturbations is None:
            out = empty_outcomes(len(g), self.controller.T)
            for i in range(len(g)):
                self._rollout(g[i], out, i)
            return apply_eligibility(out)
        if len(perturbations) != len(g):
            raise E2RError(f"{len(perturbations)} perturbations for {len(g)} genomes; give one per genome (or None)")
        pout = empty_perturbed(len(g), self.controller.T)
        for i, p in enumerate(perturbations):
            self._rollout(g[i], pout, i, perturbation=p)
            if p is not None:
                pout.perturbation[i] = p.record(*self.object_dynamics())
        return apply_eligibility(pout)

    def rollout_one(self, genome: np.ndarray, on_step: Callable[[int], None] | None = None) -> Outcomes:
        """Roll out one genome (d,) (checked and clipped); a 1-row Outcomes, like :meth:`evaluate`.

        ``on_step(t)`` is called after the physics steps of every control step ``t`` (``0..T-1``),
        then, when the object is held, every ``k`` physics steps of the hold (``t = T, T + 1, ...``);
        it may read the scene (e.g. render it) but must not change it.
        """
        g = self.controller.check(genome)
        if len(g) != 1:
            raise E2RError(f"rollout_one takes one genome, got {len(g)}; use evaluate for a batch")
        out = empty_outcomes(1, self.controller.T)
        self._rollout(g[0], out, 0, on_step=on_step)
        return apply_eligibility(out)

    def _rollout(self, genome: np.ndarray, out: Outcomes, i: int, record: list | None = None,
                 on_step: Callable[[int], None] | None = None, perturbation: Perturbation | None = None) -> int:
        """One rollout of a clipped genome; writes row ``i`` of ``out`` and returns the number of
        physics steps taken. ``record`` collects the motor commands sent at each control step (for
        the bare-stepping benchmark); ``on_step`` is the per-step hook of :meth:`rollout_one`;
        ``perturbation`` is applied after the restore (its arm noise at every control step)."""
        plan = self.controller.plan(genome)
        T, k, half = self.controller.T, self.robot_spec.sim_steps_per_control, self.controller.half_step
        arm, grip = plan.arm, plan.grip.tolist()
        moving = (~np.isnan(arm[:, 0])).tolist()  # False while the arm is frozen (closing)
        path = out.ee_path[i]
        self._g_target_closed = self._g_closed if plan.primitive < 0 else self._g_closed_by_primitive[plan.primitive]
        self.reset(perturbation)
        noise = None if perturbation is None else perturbation.arm_noise_array(T, self.robot_spec.n_arm)
        target = np.array(self.robot_spec.initial_arm, dtype=np.float64)
        frozen = None
        t_touch = -1
        table_contact = False
        resting_at_close = False
        last_grip = 0.0
        step, set_arm, ee_pose, touch_point = self.step, self.set_arm_targets, self.ee_pose, self.touch_point
        ee_position = self.ee_position
        robot_table, self_collision = self.robot_table_contact, self.self_collision
        for t in range(T):
            if t == plan.t_close:
                frozen = self.arm_positions()
                resting_at_close = self.object_on_table()
                set_arm(frozen)
                if record is not None:
                    record.append(("arm", t, frozen.copy()))
            q = arm[t]
            if noise is not None:  # noisy targets at every control step, frozen ones included
                if t == plan.t_close:
                    target = frozen
                if moving[t]:
                    target = q
                set_arm(target + noise[t])
            elif moving[t]:
                set_arm(q)
                if record is not None:
                    record.append(("arm", t, q))
            if grip[t] != last_grip:
                last_grip = grip[t]
                self.set_gripper_targets(self.gripper_targets(last_grip))
                if record is not None:
                    record.append(("grip", t, last_grip))
            step(k)
            if on_step is not None:
                on_step(t)
            if t == half:
                out.b4[i], out.b5[i] = ee_pose()
            if t_touch < 0:
                path[t] = ee_position()
                cp = touch_point()
                if cp is not None:
                    t_touch = t
                    out.b2[i], out.b3[i] = ee_pose()
                    out.contact_point[i] = self.to_object_frame(cp)
            if not table_contact and robot_table():
                table_contact = True
            if self_collision():
                out.self_collision[i] = True
                out.valid[i] = False
                out.t_close[i] = plan.t_close
                return (t + 1) * k
        out.valid[i] = True
        out.touched[i] = t_touch >= 0
        out.t_touch[i] = t_touch
        out.t_close[i] = plan.t_close
        out.table_contact[i] = table_contact
        pos = self.object_position()
        out.b1[i] = pos
        out.lift[i] = pos[2] - self._rest_z
        success = held = t_touch >= 0 and resting_at_close and self.held()
        if success:  # hold 1 s with the arm frozen where it is and the gripper closed
            here = self.arm_positions()
            set_arm(here)
            if record is not None:
                record.append(("arm", T, here))
            if on_step is None:
                step(self._hold_steps)
            else:  # the same physics steps, with the hook called after every k of them
                for j in range(self._hold_steps):
                    step(1)
                    if (j + 1) % k == 0:
                        on_step(T + j // k)
                if self._hold_steps % k:
                    on_step(T + self._hold_steps // k)
            success = self.held()
        out.success[i] = success
        out.b3[i] = canonical_quaternion(out.b3[i])
        out.b5[i] = canonical_quaternion(out.b5[i])
        return T * k + (self._hold_steps if held else 0)

    # ------------------------------------------------------------------------------------------
    # tests after the hold (the scene is where the rollout left it: the object held, arm frozen)
    def shake(self, amplitude: float, period_s: float, cycles: int, pull: float, pull_s: float,
              directions: np.ndarray) -> bool:
        """Shake then pull the held object; True when it is still held after every phase.

        Wrist shake: the last three arm joints oscillate about where they are, ``amplitude`` rad,
        ``period_s`` s, ``cycles`` periods (phases 0, 1/3, 2/3 of a period; the joints' velocity caps
        apply). Pulls: a force of ``pull`` times the object's weight (N) on its centre of mass along
        each row of ``directions`` (m, 3; unit vectors) for ``pull_s`` s each, arm frozen.
        """
        k = self.robot_spec.sim_steps_per_control
        here = self.arm_positions()
        n_ctrl = int(round(cycles * period_s / self._control_dt))
        wrist = np.arange(max(0, len(here) - 3), len(here))
        for t in range(n_ctrl):
            q = here.copy()
            phase = 2.0 * math.pi * (t + 1) * self._control_dt / period_s
            q[wrist] += amplitude * np.sin(phase + 2.0 * math.pi * np.arange(len(wrist)) / 3.0)
            self.set_arm_targets(q)
            self.step(k)
        self.set_arm_targets(here)
        self.step(int(round(0.25 / self.sim.time_step)))  # back to where it was
        if not self.held():
            return False
        weight = self.object_dynamics()[0] * float(np.linalg.norm(self.sim.gravity))
        n_pull = int(round(pull_s / self.sim.time_step))
        for d in np.asarray(directions, np.float64).reshape(-1, 3):
            self.step_with_object_force((pull * weight * d).tolist(), n_pull)
            if not self.held():
                return False
        return True

    def release(self, wait_s: float) -> bool:
        """Open the gripper (arm frozen) and wait ``wait_s`` s; True when the object stays up (touches
        neither table nor floor and is still lifted by the success height): a hook or support grasp;
        False when it falls: a squeeze grasp."""
        self.set_arm_targets(self.arm_positions())
        self.set_gripper_targets(self.gripper_targets(0.0))
        self.step(int(round(wait_s / self.sim.time_step)))
        return not self.object_supported() and self.lifted()

    def __enter__(self) -> "PhysicsWorld":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def bare_stepping(world: PhysicsWorld, record: list, steps: int) -> None:
    """The floor for the speed benchmark: restore, replay the recorded motor commands, step.

    Replays exactly the commands a rollout sent (``record`` from ``PhysicsWorld._rollout``) and
    steps the same number of physics steps, with no interpolation, contact or pose query.
    """
    world.reset()
    by_step: dict[int, list] = {}
    for kind, t, value in record:
        by_step.setdefault(t, []).append((kind, value))
    k = world.robot_spec.sim_steps_per_control
    n_ctl = -(-steps // k)
    for t in range(n_ctl):
        for kind, value in by_step.get(t, ()):
            if kind == "arm":
                world.set_arm_targets(value)
            else:
                world.set_gripper_targets(world.gripper_targets(value))
        world.step(k)
