"""PyBullet backend: the scene built and settled once per process, then every rollout restores it.

A :class:`PyBulletWorld` owns one DIRECT physics client. Its scene: a plane (the floor), a fixed
table, one object resting on the table, one fixed-base robot standing at its initial configuration
away from the object. The rollout itself is :class:`e2r.physics.base.PhysicsWorld`'s.
"""

from __future__ import annotations

import logging

import numpy as np

from e2r._pybullet import pb
from e2r.assets.packs import check_model
from e2r.errors import AssetError, E2RError
from e2r.physics.perturb import Perturbation
from e2r.physics.base import SELF_COLLISION_DEPTH, PhysicsWorld, hand_links, monitored_pairs
from e2r.assets.specs import ObjectSpec, RobotSpec, SimConfig, resolve_model

log = logging.getLogger(__name__)


class PyBulletWorld(PhysicsWorld):
    """One physics client holding the scene for ``robot`` and ``obj``.

    Build it once per process; :meth:`evaluate` then runs any number of rollouts, each starting from
    ``restoreState`` of the settled scene. ``connection_mode`` is the pybullet client kind
    (``pb.DIRECT``; ``pb.GUI`` opens a window, for ``e2r replay --gui``).
    """

    backend = "pybullet"

    def __init__(self, robot: RobotSpec, obj: ObjectSpec, sim: SimConfig | None = None,
                 connection_mode: int | None = None) -> None:
        self.cid = None
        super().__init__(robot, obj, sim)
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
        pairs = monitored_pairs(parent, self.n_links, ignore)
        self._pairs = np.array(pairs, dtype=np.int64).reshape(-1, 2)
        self._pair_links = np.unique(self._pairs) if len(pairs) else np.zeros(0, np.int64)
        lut = {int(link): i for i, link in enumerate(self._pair_links)}
        # plain-Python copies for the per-step check (numpy's per-call overhead dominates at this size)
        self._pair_links_py = [int(link) for link in self._pair_links]
        self._pair_list_py = [(lut[a], lut[b], int(a), int(b)) for a, b in pairs]
        self._arm_ids = list(r.arm_joints)
        self._arm_force = list(r.arm_force)
        self._arm_vmax = list(r.arm_max_velocity)
        self._grip = list(zip(r.gripper_joints, r.gripper_force))
        self._touch_set = frozenset(r.touch_links)
        self.hand = hand_links(parent, r.arm_joints[-1], r.success.hand_links)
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

    set_arm_targets = _send_arm

    def set_gripper_targets(self, q: np.ndarray) -> None:
        c, body, vmax = self.cid, self.robot, self.robot_spec.gripper_max_velocity
        for (j, f), qj in zip(self._grip, q.tolist()):
            pb.setJointMotorControl2(body, j, pb.POSITION_CONTROL, targetPosition=qj, force=f, maxVelocity=vmax,
                                     physicsClientId=c)

    def _send_gripper(self, frac: float) -> None:
        self.set_gripper_targets(self.gripper_targets(frac))

    def _settle(self) -> None:
        c = self.cid
        n = int(round(self.sim.settle_s / self.sim.time_step))
        for _ in range(n):
            pb.stepSimulation(physicsClientId=c)
        pos, orn = pb.getBasePositionAndOrientation(self.obj, physicsClientId=c)
        lin, _ = pb.getBaseVelocity(self.obj, physicsClientId=c)
        speed = float(np.linalg.norm(lin))
        robot_contact = bool(pb.getContactPoints(self.robot, self.obj, physicsClientId=c)
                             or pb.getContactPoints(self.robot, self.table, physicsClientId=c))
        self._accept_settled(pos, orn, speed, self.object_on_table(), robot_contact, self._spawn_com, self._spawn_orn)

    # ------------------------------------------------------------------------------------------
    # queries
    def _colliding_pairs(self):
        """The monitored robot link pairs (a, b) that penetrate, in pair order, found lazily (AABB
        prefilter, then exact query): the one definition of a self-collision on this backend."""
        if not len(self._pairs):
            return
        c, body = self.cid, self.robot
        get_aabb, closest, depth = pb.getAABB, pb.getClosestPoints, -SELF_COLLISION_DEPTH
        boxes = [get_aabb(body, link, physicsClientId=c) for link in self._pair_links_py]  # ((lo), (hi)) each
        for ia, ib, la, lb in self._pair_list_py:
            (alo, ahi), (blo, bhi) = boxes[ia], boxes[ib]
            if (alo[0] <= bhi[0] and blo[0] <= ahi[0] and alo[1] <= bhi[1] and blo[1] <= ahi[1]
                    and alo[2] <= bhi[2] and blo[2] <= ahi[2]):  # AABBs overlap: exact query, in pair order
                if closest(body, body, depth, la, lb, physicsClientId=c):  # only points deeper than 1 mm
                    yield la, lb

    def _self_collision(self) -> bool:
        """True when two monitored robot links penetrate (the first pair found ends the scan)."""
        return next(self._colliding_pairs(), None) is not None

    def self_collision_links(self) -> list[tuple[int, int]]:
        return list(self._colliding_pairs())

    def _to_object_frame(self, point_world) -> np.ndarray:
        """World point -> object model frame (metres)."""
        c = self.cid
        com_pos, com_orn = pb.getBasePositionAndOrientation(self.obj, physicsClientId=c)
        inv_pos, inv_orn = pb.invertTransform(*self._obj_inertial)
        link_pos, link_orn = pb.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)
        w2l_pos, w2l_orn = pb.invertTransform(link_pos, link_orn)
        p, _ = pb.multiplyTransforms(w2l_pos, w2l_orn, point_world, [0, 0, 0, 1])
        return np.array(p)

    to_object_frame = _to_object_frame

    # ------------------------------------------------------------------------------------------
    # the backend primitives of PhysicsWorld
    def restore(self) -> None:
        """Restore the settled scene and re-send the initial motor targets.

        ``restoreState`` alone is not enough for bit-identical rollouts: contact manifolds that did
        not exist in the saved state (e.g. a mug still held by the gripper) survive it and change
        the solver's constraint order. So the object and the robot are first moved far apart and
        one collision pass drops every manifold they are part of; the restore then recreates the
        saved ones in a fixed order.

        That is done twice: after one pass, some contact state left by the previous rollouts still
        reaches the next one (measured: a mug left untouched ended up to 2e-7 m elsewhere, depending on
        which rollouts the world had run before, so a resumed run, whose fresh workers have another
        history, drifted away from the uninterrupted one). After a second pass every rollout ends as
        in a freshly built world, whatever ran before (tested in tests/physics/test_history.py).
        """
        c = self.cid
        if self._dynamics_changed:  # a perturbed rollout changed the object's dynamics: put them back
            pb.changeDynamics(self.obj, -1, physicsClientId=c, **self._obj_dynamics)
            self._dynamics_changed = False
        for _ in range(2):
            for k, body in enumerate((self.obj, self.robot)):
                pb.resetBasePositionAndOrientation(body, [1000.0 + 100.0 * k, 1000.0, 1000.0], [0, 0, 0, 1],
                                                   physicsClientId=c)
            pb.performCollisionDetection(physicsClientId=c)
            pb.restoreState(self._state, physicsClientId=c)
        self._send_initial_targets()

    def apply_perturbation(self, p: Perturbation) -> None:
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
        d = pb.getDynamicsInfo(self.obj, -1, physicsClientId=self.cid)
        return float(d[0]), float(d[1]), float(d[6]), float(d[7])

    def step_with_object_force(self, force, n: int) -> None:
        c, obj = self.cid, self.obj
        for _ in range(n):  # an external force lasts one step in pybullet: apply it at every step
            com = pb.getBasePositionAndOrientation(obj, physicsClientId=c)[0]
            pb.applyExternalForce(obj, -1, force, com, pb.WORLD_FRAME, physicsClientId=c)
            pb.stepSimulation(physicsClientId=c)

    def step(self, n: int) -> None:
        step, c = pb.stepSimulation, self.cid
        for _ in range(n):
            step(physicsClientId=c)

    def arm_positions(self) -> np.ndarray:
        return np.array([s[0] for s in pb.getJointStates(self.robot, self._arm_ids, physicsClientId=self.cid)])

    def ee_pose(self) -> tuple:
        ls = pb.getLinkState(self.robot, self.robot_spec.ee_link, physicsClientId=self.cid)
        return ls[4], ls[5]

    def ee_position(self):
        return pb.getLinkState(self.robot, self.robot_spec.ee_link, physicsClientId=self.cid)[4]

    def object_position(self) -> tuple:
        return pb.getBasePositionAndOrientation(self.obj, physicsClientId=self.cid)[0]

    def touch_point(self):
        touch = self._touch_set
        for cp in pb.getContactPoints(self.robot, self.obj, physicsClientId=self.cid):
            if cp[3] in touch:
                return cp[6]
        return None

    def object_on_table(self) -> bool:
        return bool(pb.getContactPoints(self.obj, self.table, physicsClientId=self.cid))

    def object_contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        cps = pb.getContactPoints(self.robot, self.obj, physicsClientId=self.cid)
        link = np.array([cp[3] for cp in cps], np.int64)
        depth = np.array([-cp[8] for cp in cps], np.float64)
        # the normal on B (the object) points towards A (the robot), so A pushes B along -normal;
        # the friction forces act on B along their directions as reported (checked: the forces of
        # a still, held object sum to its weight, tests/physics/test_success_rule.py)
        f = np.array([-cp[9] * np.array(cp[7]) + cp[10] * np.array(cp[11]) + cp[12] * np.array(cp[13])
                      for cp in cps], np.float64).reshape(-1, 3)
        return link, depth, f

    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        lin, ang = pb.getBaseVelocity(self.obj, physicsClientId=self.cid)
        return np.array(lin, np.float64), np.array(ang, np.float64)

    def object_robot_links(self) -> frozenset[int]:
        return frozenset(cp[3] for cp in pb.getContactPoints(self.robot, self.obj, physicsClientId=self.cid))

    def object_supported(self) -> bool:
        c, obj = self.cid, self.obj
        return bool(pb.getContactPoints(obj, self.table, physicsClientId=c)
                    or pb.getContactPoints(obj, self.plane, physicsClientId=c))

    def robot_table_contact(self) -> bool:
        return bool(pb.getContactPoints(self.robot, self.table, physicsClientId=self.cid))

    self_collision = _self_collision

    def joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        js = pb.getJointStates(self.robot, list(self._arm_ids) + list(self.robot_spec.gripper_joints),
                               physicsClientId=self.cid)
        return np.array([s[0] for s in js], np.float64), np.array([s[1] for s in js], np.float64)

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        pos, orn = pb.getBasePositionAndOrientation(self.obj, physicsClientId=self.cid)
        return np.array(pos, np.float64), np.array(orn, np.float64)

    def contact_flags(self) -> tuple[bool, bool, bool, bool]:
        c = self.cid
        ro = pb.getContactPoints(self.robot, self.obj, physicsClientId=c)
        touch = self._touch_set
        return (any(cp[3] in touch for cp in ro), bool(ro),
                bool(pb.getContactPoints(self.robot, self.table, physicsClientId=c)),
                bool(pb.getContactPoints(self.obj, self.table, physicsClientId=c)))

    def version(self) -> str:
        return f"pybullet {pybullet_version()}"

    def close(self) -> None:
        if self.cid is not None and pb.isConnected(self.cid):
            pb.disconnect(self.cid)
        self.cid = None


def pybullet_version() -> str:
    """The installed pybullet's version (its distribution metadata; the API date if that is missing)."""
    from importlib import metadata

    try:
        return metadata.version("pybullet")
    except metadata.PackageNotFoundError:  # pragma: no cover
        return f"api {pb.getAPIVersion()}"
