"""PyBullet world: built and settled once per process, then every rollout restores that state.

This is the only module (with :mod:`e2r.task`) that imports pybullet. A :class:`World` owns one
DIRECT physics client. Its scene: a plane (the floor), a fixed table, one object resting on the
table, one fixed-base robot standing at its initial configuration away from the object.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from e2r._pybullet import pb
from e2r.controller import controller_for
from e2r.errors import AssetError, E2RError
from e2r.assets import check_model
from e2r.outcome import Outcomes, apply_eligibility, canonical_quaternion, empty_outcomes
from e2r.perturb import Perturbation, PerturbedOutcomes, empty_perturbed
from e2r.specs import ObjectSpec, RobotSpec, SimConfig, resolve_model

log = logging.getLogger(__name__)

SELF_COLLISION_DEPTH = 1e-3
"""m: robot link pairs penetrating deeper than this count as a self-collision."""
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


class World:
    """One physics client holding the scene for ``robot`` and ``obj``.

    Build it once per process; :meth:`evaluate` then runs any number of rollouts, each starting from
    ``restoreState`` of the settled scene. ``connection_mode`` is the pybullet client kind
    (``pb.DIRECT``; ``pb.GUI`` opens a window, for ``e2r replay --gui``).
    """

    def __init__(self, robot: RobotSpec, obj: ObjectSpec, sim: SimConfig | None = None,
                 connection_mode: int | None = None) -> None:
        self.robot_spec = robot = robot.for_object(obj.name)
        self.object_spec = obj
        self.sim = sim or SimConfig()
        self.controller = controller_for(robot, self.sim)
        self.cid = None
        mode = pb.DIRECT if connection_mode is None else connection_mode
        cid = pb.connect(mode)
        if cid < 0:
            raise E2RError("cannot open a pybullet GUI window (no display, or another GUI client is already open)"
                           if mode == pb.GUI else f"cannot connect to pybullet (connection mode {mode})")
        self.cid = cid
        try:
            self._build()
        except Exception:
            pb.disconnect(self.cid)
            raise

    # ------------------------------------------------------------------------------------------
    # building
    def _build(self) -> None:
        c, r, s = self.cid, self.robot_spec, self.sim
        pb.resetSimulation(physicsClientId=c)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=s.time_step,
            numSolverIterations=s.solver_iterations,
            numSubSteps=0,
            deterministicOverlappingPairs=s.deterministic_overlapping_pairs,
            physicsClientId=c,
        )
        pb.setGravity(*s.gravity, physicsClientId=c)
        scene = r.scene
        plane_path = resolve_model("pybullet_data", "plane.urdf")
        self.plane = pb.loadURDF(str(plane_path), [0, 0, scene.floor_z], useFixedBase=True, physicsClientId=c)
        self.table = self._make_table()
        self.robot = self._load_robot()
        self.obj = self._load_object()
        self._setup_robot()
        self._settle()
        self._state = pb.saveState(physicsClientId=c)

    def _make_table(self) -> int:
        c, sc = self.cid, self.robot_spec.scene
        hx, hy = sc.table_half_extents
        ht = sc.table_thickness / 2.0
        top_center_z = sc.top_z - ht
        leg_h = (top_center_z - ht - sc.floor_z) / 2.0
        color = [0.55, 0.4, 0.25, 1.0]
        top_col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[hx, hy, ht], physicsClientId=c)
        top_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[hx, hy, ht], rgbaColor=color, physicsClientId=c)
        legs = []
        if leg_h > 0:
            w = sc.leg_half_width
            leg_col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[w, w, leg_h], physicsClientId=c)
            leg_vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=[w, w, leg_h], rgbaColor=color, physicsClientId=c)
            for sx in (-1, 1):
                for sy in (-1, 1):
                    legs.append(((sx * (hx - w), sy * (hy - w), -ht - leg_h), leg_col, leg_vis))
        body = pb.createMultiBody(
            baseMass=0,
            baseCollisionShapeIndex=top_col,
            baseVisualShapeIndex=top_vis,
            basePosition=[sc.table_center_xy[0], sc.table_center_xy[1], top_center_z],
            linkMasses=[0] * len(legs),
            linkCollisionShapeIndices=[leg[1] for leg in legs],
            linkVisualShapeIndices=[leg[2] for leg in legs],
            linkPositions=[leg[0] for leg in legs],
            linkOrientations=[[0, 0, 0, 1]] * len(legs),
            linkInertialFramePositions=[[0, 0, 0]] * len(legs),
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * len(legs),
            linkParentIndices=[0] * len(legs),
            linkJointTypes=[pb.JOINT_FIXED] * len(legs),
            linkJointAxis=[[0, 0, 1]] * len(legs),
            physicsClientId=c,
        )
        for link in range(-1, len(legs)):
            pb.changeDynamics(body, link, lateralFriction=sc.table_friction, physicsClientId=c)
        return body

    def _load_robot(self) -> int:
        c, r = self.cid, self.robot_spec
        path = resolve_model(r.root, r.model)
        check_model(path)
        try:
            if path.suffix.lower() == ".sdf":
                bodies = pb.loadSDF(str(path), physicsClientId=c)
                if not bodies:
                    raise pb.error("no body in SDF")
                body = bodies[0]
            else:
                flags = 0
                for name in r.load_flags:
                    if not hasattr(pb, name):
                        raise AssetError(f"robot spec {r.name!r}: unknown pybullet flag {name!r} in 'load_flags'")
                    flags |= getattr(pb, name)
                body = pb.loadURDF(str(path), useFixedBase=True, flags=flags, physicsClientId=c)
        except pb.error as exc:
            raise AssetError(f"cannot load robot model {path} (field 'model' of robot {r.name!r}): {exc}; "
                             "is it a valid URDF/SDF?") from None
        base_pos, base_orn = tuple(r.base_position), tuple(r.base_orientation)
        if r.base_frame == "link":  # the spec gives the link frame; PyBullet places the inertial frame
            local = pb.getDynamicsInfo(body, -1, physicsClientId=c)[3:5]
            base_pos, base_orn = pb.multiplyTransforms(base_pos, base_orn, local[0], local[1])
        pb.resetBasePositionAndOrientation(body, base_pos, base_orn, physicsClientId=c)
        if pb.getDynamicsInfo(body, -1, physicsClientId=c)[0] > 0:  # SDF with a free base: pin it
            pb.createConstraint(body, -1, -1, -1, pb.JOINT_FIXED, [0, 0, 0], [0, 0, 0], base_pos,
                                childFrameOrientation=base_orn, physicsClientId=c)
        n = pb.getNumJoints(body, physicsClientId=c)
        used = list(r.arm_joints) + list(r.gripper_joints) + [j for j, _ in r.held_joints]
        for j in used + [r.ee_link] + list(r.touch_links):
            if not -1 <= j < n:
                raise AssetError(f"robot spec {r.name!r}: joint/link id {j} does not exist in {path} ({n} joints)")
        self.n_links = n
        return body

    def _load_object(self) -> int:
        c, o, sc = self.cid, self.object_spec, self.robot_spec.scene
        path = resolve_model(o.root, o.model)
        check_model(path)
        if path.suffix.lower() != ".urdf":
            raise AssetError(f"object {o.name!r}: field 'model' must name a .urdf file, got {path}")
        flags = pb.URDF_USE_INERTIA_FROM_FILE if o.use_inertia_from_file else 0
        pos = [sc.object_xy[0], sc.object_xy[1], sc.top_z + o.spawn_height]
        orn = pb.getQuaternionFromEuler([0, 0, o.yaw])
        try:
            body = pb.loadURDF(str(path), pos, orn, flags=flags, globalScaling=o.global_scaling, physicsClientId=c)
        except pb.error as exc:
            raise AssetError(f"cannot load object model {path} (field 'model' of object {o.name!r}): {exc}; "
                             "is it a valid URDF?") from None
        info = pb.getDynamicsInfo(body, -1, physicsClientId=c)
        kw: dict = dict(
            lateralFriction=o.lateral_friction,
            spinningFriction=o.spinning_friction,
            rollingFriction=o.rolling_friction,
        )
        if o.mass is not None:
            kw["mass"] = o.mass
            inertia = o.inertia_diagonal or tuple(np.array(info[2]) * (o.mass / info[0]))
            kw["localInertiaDiagonal"] = list(inertia)
        elif o.inertia_diagonal is not None:
            kw["localInertiaDiagonal"] = list(o.inertia_diagonal)
        pb.changeDynamics(body, -1, physicsClientId=c, **kw)
        d = pb.getDynamicsInfo(body, -1, physicsClientId=c)  # the settled scene's dynamics, put back after a perturbation
        self._obj_dynamics = {"mass": d[0], "lateralFriction": d[1], "localInertiaDiagonal": list(d[2]),
                              "rollingFriction": d[6], "spinningFriction": d[7]}
        self._dynamics_changed = False
        # model-frame <- inertial-frame transform, to express contact points in the model frame
        self._obj_inertial = (tuple(info[3]), tuple(info[4]))
        self._spawn_com, self._spawn_orn = (np.array(v) for v in pb.getBasePositionAndOrientation(body, physicsClientId=c))
        return body

    def _setup_robot(self) -> None:
        c, r, body = self.cid, self.robot_spec, self.robot
        for j, q in zip(r.arm_joints, r.initial_arm):
            pb.resetJointState(body, j, q, physicsClientId=c)
        for j, q in r.held_joints:
            pb.resetJointState(body, j, q, physicsClientId=c)
        for j, q in zip(r.gripper_joints, r.gripper_open):
            pb.resetJointState(body, j, q, physicsClientId=c)
        for link, mu in r.link_friction:
            pb.changeDynamics(body, link, lateralFriction=mu, physicsClientId=c)
        # self-collision: the robot is loaded without intra-body collision, so it is monitored with
        # closest-point queries on link pairs (parent-child and ignored pairs excluded)
        parent = {j: pb.getJointInfo(body, j, physicsClientId=c)[16] for j in range(self.n_links)}
        ignore = r.ignored_pairs()
        pairs = []
        for a in range(-1, self.n_links):
            for b in range(a + 1, self.n_links):
                if parent.get(b) == a or (a, b) in ignore:
                    continue
                pairs.append((a, b))
        self._pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        self._pair_links = np.unique(self._pairs) if len(pairs) else np.zeros(0, np.int64)
        lut = {int(link): i for i, link in enumerate(self._pair_links)}
        self._pair_rows = np.array([[lut[a], lut[b]] for a, b in pairs], dtype=np.int64).reshape(-1, 2)
        # plain-Python copies for the per-step check (numpy's per-call overhead dominates at this size)
        self._pair_links_py = [int(link) for link in self._pair_links]
        self._pair_list_py = [(lut[a], lut[b], int(a), int(b)) for a, b in pairs]
        self._arm_ids = list(r.arm_joints)
        self._arm_force = list(r.arm_force)
        self._arm_vmax = list(r.arm_max_velocity)
        self._g_open = np.array(r.gripper_open)
        self._g_closed = np.array(r.gripper_closed)
        # closed targets per closing primitive: the primitive's open joints keep their open target
        self._g_closed_by_primitive = np.array(
            [[o if j in set(prim) else cl for j, o, cl in zip(r.gripper_joints, r.gripper_open, r.gripper_closed)]
             for prim in r.grasp_primitives]).reshape(len(r.grasp_primitives), len(r.gripper_joints))
        self._g_target_closed = self._g_closed
        self._touch_set = frozenset(r.touch_links)
        self._control_dt = self.sim.time_step * r.sim_steps_per_control
        self._hold_steps = int(round(r.success.hold_s / self.sim.time_step))
        self._send_initial_targets()

    def _send_initial_targets(self) -> None:
        """Motor targets are not part of a saved state: send them after every restore."""
        r = self.robot_spec
        self._send_arm(np.array(r.initial_arm))
        self._send_gripper(0.0)
        for j, q in r.held_joints:
            pb.setJointMotorControl2(self.robot, j, pb.POSITION_CONTROL, targetPosition=q, force=r.held_force,
                                     physicsClientId=self.cid)

    def _send_arm(self, q: np.ndarray) -> None:
        c, body = self.cid, self.robot
        for j, qj, f, v in zip(self._arm_ids, q.tolist(), self._arm_force, self._arm_vmax):
            pb.setJointMotorControl2(body, j, pb.POSITION_CONTROL, targetPosition=qj, force=f, maxVelocity=v,
                                     physicsClientId=c)

    def _send_gripper(self, frac: float) -> None:
        r = self.robot_spec
        target = self._g_open + frac * (self._g_target_closed - self._g_open)
        for j, qj, f in zip(r.gripper_joints, target.tolist(), r.gripper_force):
            pb.setJointMotorControl2(self.robot, j, pb.POSITION_CONTROL, targetPosition=qj, force=f,
                                     maxVelocity=r.gripper_max_velocity, physicsClientId=self.cid)

    def _settle(self) -> None:
        c = self.cid
        n = int(round(self.sim.settle_s / self.sim.time_step))
        for _ in range(n):
            pb.stepSimulation(physicsClientId=c)
        pos, orn = pb.getBasePositionAndOrientation(self.obj, physicsClientId=c)
        lin, _ = pb.getBaseVelocity(self.obj, physicsClientId=c)
        speed = float(np.linalg.norm(lin))
        name, rname = self.object_spec.name, self.robot_spec.name
        if not pb.getContactPoints(self.obj, self.table, physicsClientId=c):
            raise AssetError(f"object {name!r} does not rest on the table of robot {rname!r} after settling (now at "
                             f"{np.round(pos, 3).tolist()}); check the robot's scene 'object_xy' (or its 'per_object' "
                             "entry) and the object's 'spawn_height'")
        if speed > self.sim.rest_speed:
            raise AssetError(f"object {name!r} does not come to rest on the table (speed {speed:.3g} m/s after "
                             f"{self.sim.settle_s} s; it rolls or rocks); give it a stable resting pose (re-origin "
                             "its model on a flat face, or re-import the mesh with 'e2r assets import-object', which "
                             "finds one) and check its mass, inertia and collision mesh")
        slide = float(np.linalg.norm(np.array(pos[:2]) - self._spawn_com[:2]))
        turn = np.degrees(2.0 * np.arccos(min(1.0, abs(float(np.dot(orn, self._spawn_orn))))))
        if slide > SETTLE_MAX_SLIDE or turn > SETTLE_MAX_TURN_DEG:
            raise AssetError(f"object {name!r} does not stay where it is spawned while settling: it moved "
                             f"{100 * slide:.1f} cm and turned {turn:.0f} deg (it tips over, rolls or slides); give "
                             "its model a stable resting pose: frame on a flat face below the centre of mass, z up "
                             "('e2r assets import-object' finds one)")
        if pb.getContactPoints(self.robot, self.obj, physicsClientId=c) or pb.getContactPoints(self.robot, self.table, physicsClientId=c):
            raise AssetError(f"robot {rname!r} touches the object {name!r} or the table in its initial configuration; "
                             "check its 'initial_arm', 'base_position' and the scene")
        self.info = SceneInfo(
            rest_position=tuple(float(x) for x in pos),
            rest_orientation=tuple(float(x) for x in orn),
            settle_drift=float(np.linalg.norm(np.array(pos) - self._spawn_com)),
            settle_speed=speed,
            table_top_z=self.robot_spec.scene.top_z,
        )
        self._rest_z = pos[2]

    # ------------------------------------------------------------------------------------------
    # queries
    def _self_collision(self) -> bool:
        """True when two monitored robot links penetrate (AABB prefilter, then exact query)."""
        if not len(self._pairs):
            return False
        c, body = self.cid, self.robot
        get_aabb, closest, depth = pb.getAABB, pb.getClosestPoints, -SELF_COLLISION_DEPTH
        boxes = [get_aabb(body, link, physicsClientId=c) for link in self._pair_links_py]  # ((lo), (hi)) each
        for ia, ib, la, lb in self._pair_list_py:
            (alo, ahi), (blo, bhi) = boxes[ia], boxes[ib]
            if (alo[0] <= bhi[0] and blo[0] <= ahi[0] and alo[1] <= bhi[1] and blo[1] <= ahi[1]
                    and alo[2] <= bhi[2] and blo[2] <= ahi[2]):  # AABBs overlap: exact query, in pair order
                if closest(body, body, depth, la, lb, physicsClientId=c):  # only points deeper than 1 mm
                    return True
        return False

    def _grasped(self) -> bool:
        """Object held: touches a touch link, touches neither table nor floor, lifted enough."""
        c, obj = self.cid, self.obj
        if pb.getContactPoints(obj, self.table, physicsClientId=c) or pb.getContactPoints(obj, self.plane, physicsClientId=c):
            return False
        z = pb.getBasePositionAndOrientation(obj, physicsClientId=c)[0][2]
        if z - self._rest_z < self.robot_spec.success.lift_height:
            return False
        touch = self._touch_set
        return any(cp[3] in touch for cp in pb.getContactPoints(self.robot, obj, physicsClientId=c))

    def _to_object_frame(self, point_world) -> np.ndarray:
        """World point -> object model frame (metres)."""
        c = self.cid
        com_pos, com_orn = pb.getBasePositionAndOrientation(self.obj, physicsClientId=c)
        inv_pos, inv_orn = pb.invertTransform(*self._obj_inertial)
        link_pos, link_orn = pb.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)
        w2l_pos, w2l_orn = pb.invertTransform(link_pos, link_orn)
        p, _ = pb.multiplyTransforms(w2l_pos, w2l_orn, point_world, [0, 0, 0, 1])
        return np.array(p)

    # ------------------------------------------------------------------------------------------
    # rollouts
    def reset(self, perturbation: Perturbation | None = None) -> None:
        """Restore the settled scene and re-send the initial motor targets, then apply ``perturbation``.

        ``restoreState`` alone is not enough for bit-identical rollouts: contact manifolds that did
        not exist in the saved state (e.g. a mug still held by the gripper) survive it and change
        the solver's constraint order. So the object and the robot are first moved far apart and
        one collision pass drops every manifold they are part of; the restore then recreates the
        saved ones in a fixed order.
        """
        c = self.cid
        if self._dynamics_changed:  # a perturbed rollout changed the object's dynamics: put them back
            pb.changeDynamics(self.obj, -1, physicsClientId=c, **self._obj_dynamics)
            self._dynamics_changed = False
        for k, body in enumerate((self.obj, self.robot)):
            pb.resetBasePositionAndOrientation(body, [1000.0 + 100.0 * k, 1000.0, 1000.0], [0, 0, 0, 1], physicsClientId=c)
        pb.performCollisionDetection(physicsClientId=c)
        pb.restoreState(self._state, physicsClientId=c)
        self._send_initial_targets()
        if perturbation is not None:
            self._apply_perturbation(perturbation)

    def _apply_perturbation(self, p: Perturbation) -> None:
        """Change the restored scene as ``p`` says (object pose and dynamics, initial arm joints)."""
        c, obj = self.cid, self.obj
        if p.object_offset is not None or p.object_rotation is not None:
            pos, orn = pb.getBasePositionAndOrientation(obj, physicsClientId=c)
            if p.object_offset is not None:
                pos = [a + b for a, b in zip(pos, p.object_offset)]
            if p.object_rotation is not None:  # as the authors: Euler angles of the pose plus the offsets
                euler = [a + b for a, b in zip(pb.getEulerFromQuaternion(orn), p.object_rotation)]
                orn = pb.getQuaternionFromEuler(euler)
            pb.resetBasePositionAndOrientation(obj, pos, orn, physicsClientId=c)
        if p.changes_dynamics:
            nominal = self._obj_dynamics
            kw = {}
            for key, name in (("lateralFriction", "lateral_friction"), ("rollingFriction", "rolling_friction"),
                              ("spinningFriction", "spinning_friction")):
                if getattr(p, name) is not None:
                    kw[key] = float(getattr(p, name))
            if p.mass_scale is not None:
                kw["mass"] = nominal["mass"] * p.mass_scale
                kw["localInertiaDiagonal"] = [v * p.mass_scale for v in nominal["localInertiaDiagonal"]]
            pb.changeDynamics(obj, -1, physicsClientId=c, **kw)
            self._dynamics_changed = True
        if p.joint_offset is not None:
            if len(p.joint_offset) > len(self._arm_ids):
                raise E2RError(f"perturbation joint_offset has {len(p.joint_offset)} values; robot "
                               f"{self.robot_spec.name!r} has {len(self._arm_ids)} arm joints")
            for j, q0, dq in zip(self._arm_ids, self.robot_spec.initial_arm, p.joint_offset):
                pb.resetJointState(self.robot, j, q0 + dq, physicsClientId=c)

    def object_dynamics(self) -> tuple[float, float, float, float]:
        """The object's (mass kg, lateral, rolling, spinning friction) in force now."""
        d = pb.getDynamicsInfo(self.obj, -1, physicsClientId=self.cid)
        return float(d[0]), float(d[1]), float(d[6]), float(d[7])

    def evaluate(self, genomes: np.ndarray, perturbations: list[Perturbation | None] | None = None) -> Outcomes:
        """Roll out a (n, d) batch of genomes; see :class:`e2r.outcome.Outcomes`.

        ``perturbations`` (one per genome, None entries allowed): each rollout is perturbed after the
        restore (:mod:`e2r.perturb`) and the result is a :class:`e2r.perturb.PerturbedOutcomes`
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
        c, body, obj = self.cid, self.robot, self.obj
        plan = self.controller.plan(genome)
        T, k, half = self.controller.T, self.robot_spec.sim_steps_per_control, self.controller.T // 2
        ee = self.robot_spec.ee_link
        touch = self._touch_set
        arm, grip = plan.arm, plan.grip
        path = out.ee_path[i]
        self._g_target_closed = self._g_closed if plan.primitive < 0 else self._g_closed_by_primitive[plan.primitive]
        self.reset(perturbation)
        noise = None if perturbation is None else perturbation.arm_noise_array(T, len(self._arm_ids))
        target = np.array(self.robot_spec.initial_arm, dtype=np.float64)
        t_touch = -1
        table_contact = False
        resting_at_close = False
        frozen = None
        last_grip = 0.0
        step = pb.stepSimulation
        get_contacts = pb.getContactPoints
        get_link = pb.getLinkState
        for t in range(T):
            if t == plan.t_close:
                frozen = np.array([s[0] for s in pb.getJointStates(body, self._arm_ids, physicsClientId=c)])
                resting_at_close = bool(get_contacts(obj, self.table, physicsClientId=c))
                self._send_arm(frozen)
                if record is not None:
                    record.append(("arm", t, frozen.copy()))
            q = arm[t]
            if noise is not None:  # noisy targets at every control step, frozen ones included
                if t == plan.t_close:
                    target = frozen
                if not np.isnan(q[0]):
                    target = q
                self._send_arm(target + noise[t])
            elif not np.isnan(q[0]):
                self._send_arm(q)
                if record is not None:
                    record.append(("arm", t, q))
            if grip[t] != last_grip:
                last_grip = float(grip[t])
                self._send_gripper(last_grip)
                if record is not None:
                    record.append(("grip", t, last_grip))
            for _ in range(k):
                step(physicsClientId=c)
            if on_step is not None:
                on_step(t)
            if t_touch < 0 or t == half:
                ls = get_link(body, ee, physicsClientId=c)
                if t == half:
                    out.b4[i] = ls[4]
                    out.b5[i] = ls[5]
                if t_touch < 0:
                    path[t] = ls[4]
                    for cp in get_contacts(body, obj, physicsClientId=c):
                        if cp[3] in touch:
                            t_touch = t
                            out.b2[i] = ls[4]
                            out.b3[i] = ls[5]
                            out.contact_point[i] = self._to_object_frame(cp[6])
                            break
            if not table_contact and get_contacts(body, self.table, physicsClientId=c):
                table_contact = True
            if self._self_collision():
                out.self_collision[i] = True
                out.valid[i] = False
                out.t_close[i] = plan.t_close
                return (t + 1) * k
        out.valid[i] = True
        out.touched[i] = t_touch >= 0
        out.t_touch[i] = t_touch
        out.t_close[i] = plan.t_close
        out.table_contact[i] = table_contact
        pos = pb.getBasePositionAndOrientation(obj, physicsClientId=c)[0]
        out.b1[i] = pos
        out.lift[i] = pos[2] - self._rest_z
        success = held = t_touch >= 0 and resting_at_close and self._grasped()
        if success:  # hold 1 s with the arm frozen where it is and the gripper closed
            here = np.array([s[0] for s in pb.getJointStates(body, self._arm_ids, physicsClientId=c)])
            self._send_arm(here)
            if record is not None:
                record.append(("arm", T, here))
            if on_step is None:
                for _ in range(self._hold_steps):
                    step(physicsClientId=c)
            else:  # the same physics steps, with the hook called after every k of them
                for j in range(self._hold_steps):
                    step(physicsClientId=c)
                    if (j + 1) % k == 0:
                        on_step(T + j // k)
                if self._hold_steps % k:
                    on_step(T + self._hold_steps // k)
            success = self._grasped()
        out.success[i] = success
        out.b3[i] = canonical_quaternion(out.b3[i])
        out.b5[i] = canonical_quaternion(out.b5[i])
        return T * k + (self._hold_steps if held else 0)

    # ------------------------------------------------------------------------------------------
    # tests after the hold (the scene is where the rollout left it: the object held, arm frozen)
    def _arm_now(self) -> np.ndarray:
        return np.array([s[0] for s in pb.getJointStates(self.robot, self._arm_ids, physicsClientId=self.cid)])

    def shake(self, amplitude: float, period_s: float, cycles: int, pull: float, pull_s: float,
              directions: np.ndarray) -> bool:
        """Shake then pull the held object; True when it is still held after every phase.

        Wrist shake: the last three arm joints oscillate about where they are, ``amplitude`` rad,
        ``period_s`` s, ``cycles`` periods (phases 0, 1/3, 2/3 of a period; the joints' velocity caps
        apply). Pulls: a force of ``pull`` times the object's weight (N) on its centre of mass along
        each row of ``directions`` (m, 3; unit vectors) for ``pull_s`` s each, arm frozen.
        """
        c, k = self.cid, self.robot_spec.sim_steps_per_control
        here = self._arm_now()
        n_ctrl = int(round(cycles * period_s / self._control_dt))
        wrist = np.arange(max(0, len(here) - 3), len(here))
        for t in range(n_ctrl):
            q = here.copy()
            phase = 2.0 * math.pi * (t + 1) * self._control_dt / period_s
            q[wrist] += amplitude * np.sin(phase + 2.0 * math.pi * np.arange(len(wrist)) / 3.0)
            self._send_arm(q)
            for _ in range(k):
                pb.stepSimulation(physicsClientId=c)
        self._send_arm(here)
        for _ in range(int(round(0.25 / self.sim.time_step))):  # back to where it was
            pb.stepSimulation(physicsClientId=c)
        if not self._grasped():
            return False
        weight = self.object_dynamics()[0] * float(np.linalg.norm(self.sim.gravity))
        n_pull = int(round(pull_s / self.sim.time_step))
        for d in np.asarray(directions, np.float64).reshape(-1, 3):
            force = (pull * weight * d).tolist()
            for _ in range(n_pull):  # an external force lasts one step in pybullet: apply it at every step
                com = pb.getBasePositionAndOrientation(self.obj, physicsClientId=c)[0]
                pb.applyExternalForce(self.obj, -1, force, com, pb.WORLD_FRAME, physicsClientId=c)
                pb.stepSimulation(physicsClientId=c)
            if not self._grasped():
                return False
        return True

    def release(self, wait_s: float) -> bool:
        """Open the gripper (arm frozen) and wait ``wait_s`` s; True when the object stays up (touches
        neither table nor floor and is still lifted by the success height): a hook or support grasp;
        False when it falls: a squeeze grasp."""
        c = self.cid
        self._send_arm(self._arm_now())
        self._send_gripper(0.0)
        for _ in range(int(round(wait_s / self.sim.time_step))):
            pb.stepSimulation(physicsClientId=c)
        if pb.getContactPoints(self.obj, self.table, physicsClientId=c) or pb.getContactPoints(self.obj, self.plane, physicsClientId=c):
            return False
        z = pb.getBasePositionAndOrientation(self.obj, physicsClientId=c)[0][2]
        return z - self._rest_z >= self.robot_spec.success.lift_height

    def close(self) -> None:
        if self.cid is not None and pb.isConnected(self.cid):
            pb.disconnect(self.cid)
        self.cid = None

    def __enter__(self) -> "World":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def bare_stepping(world: World, record: list, steps: int) -> None:
    """The floor for the speed benchmark: restore, replay the recorded motor commands, step.

    Replays exactly the commands a rollout sent (``record`` from ``World._rollout``) and steps the
    same number of physics steps, with no interpolation, contact or pose query.
    """
    world.reset()
    by_step: dict[int, list] = {}
    for kind, t, value in record:
        by_step.setdefault(t, []).append((kind, value))
    k = world.robot_spec.sim_steps_per_control
    c = world.cid
    for t in range(int(math.ceil(steps / k))):
        for kind, value in by_step.get(t, ()):
            if kind == "arm":
                world._send_arm(value)
            else:
                world._send_gripper(value)
        for _ in range(k):
            pb.stepSimulation(physicsClientId=c)
