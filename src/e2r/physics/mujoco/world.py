"""The MuJoCo world: :class:`MuJoCoWorld`, the backend primitives of
:class:`e2r.physics.base.PhysicsWorld` over a compiled ``MjModel``."""

from __future__ import annotations

import contextlib

import numpy as np

from e2r.assets.specs import ObjectSpec, RobotSpec, SimConfig
from e2r.errors import AssetError, E2RError
from e2r.outcome import quat_matrix
from e2r.physics.base import SELF_COLLISION_DEPTH, PhysicsWorld, hand_links
from e2r.physics.mujoco.scene import check_collision_meshes, read_scene
from e2r.physics.mujoco.settings import SETTINGS, MuJoCoSettings, mujoco_version
from e2r.physics.mujoco.spec import (
    OBJECT,
    PLANE,
    ROBOT,
    TABLE,
    TOUCH,
    _compile,
    build_spec,
)
from e2r.physics.perturb import Perturbation

try:
    import mujoco
except ImportError:  # pragma: no cover - mujoco is the optional extra e2r[mujoco]
    mujoco = None

class MuJoCoWorld(PhysicsWorld):
    """The scene of :class:`e2r.physics.pybullet.PyBulletWorld`, simulated by MuJoCo."""

    backend = "mujoco"

    def __init__(self, robot: RobotSpec, obj: ObjectSpec, sim: SimConfig | None = None,
                 settings: MuJoCoSettings | None = None) -> None:
        if mujoco is None:
            raise E2RError("the MuJoCo backend needs the mujoco package: pip install 'e2r[mujoco]' (mujoco==4.0.1)")
        self.m = None
        super().__init__(robot, obj, sim)
        self.settings = st = settings or SETTINGS
        r = self.robot_spec
        from e2r.assets.specs import resolve_model

        for what, path in ((f"robot {r.name!r}", resolve_model(r.root, r.model)),
                           (f"object {obj.name!r}", resolve_model(obj.root, obj.model))):
            check_collision_meshes(path, what)
        scene = read_scene(r, obj, self.sim)
        self.scene_model = scene
        spec, classes = build_spec(scene, r, obj, self.sim, st)
        self.m = m = _compile(spec, f"robot {r.name!r} ({scene.robot_file}) with object {obj.name!r} "
                                    f"({scene.object_file})")
        self.d = d = mujoco.MjData(m)
        # lookup tables
        code = np.zeros(m.ngeom, np.int64)
        for name, cl in classes.items():
            code[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)] = cl
        self._gcode = code
        # the robot link (PyBullet index) of each robot geom ("r<link>_<k>"), -2 for the others
        glink = np.full(m.ngeom, -2, np.int64)
        for name, cl in classes.items():
            if cl & ROBOT:
                glink[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)] = int(name[1:].rsplit("_", 1)[0])
        self._glink = glink
        self.hand = hand_links({lk.index: lk.parent for lk in scene.robot if lk.index >= 0}, r.arm_joints[-1],
                               r.success.hand_links)
        self._obj_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "object")
        self._ee_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
        qadr = lambda j: int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"j{j}")])  # noqa: E731
        self._arm_q = np.array([qadr(j) for j in r.arm_joints])
        act_joints = list(r.arm_joints) + list(r.gripper_joints) + [j for j, _ in r.held_joints]
        self._act_q = np.array([qadr(j) for j in act_joints])
        self._act_dof = np.array([int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"j{j}")])
                                  for j in act_joints], np.int64)
        self._n_arm, self._n_grip = r.n_arm, len(r.gripper_joints)
        self._target = np.concatenate([np.array(r.initial_arm, float), self._g_open,
                                       np.array([q for _, q in r.held_joints], float)])
        self._inv_tau = 1.0 / (st.servo_tau_steps * self.sim.time_step)
        self._k = r.sim_steps_per_control
        self._sub = int(st.substeps)
        self._stride = int(st.stride)
        if self._stride < 1 or self._k % self._stride:
            raise AssetError(f"MuJoCo stride {st.stride} must be a divisor of robot {r.name!r}'s "
                             f"sim_steps_per_control ({self._k}); choose a stride that divides it")
        obj_free = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "object_free")
        self._obj_qadr = int(m.jnt_qposadr[obj_free])
        self._obj_dadr = int(m.jnt_dofadr[obj_free])
        mass = float(m.body_mass[self._obj_body])
        m.dof_damping[self._obj_dadr:self._obj_dadr + 3] = st.link_damping * mass
        m.dof_damping[self._obj_dadr + 3:self._obj_dadr + 6] = st.link_damping * m.body_inertia[self._obj_body]
        ip, iq = scene.obj_inertial  # object model frame <- inertial frame
        self._obj_ipos = np.array(ip)
        self._obj_irot = quat_matrix(iq)
        self._nominal = (m.body_mass[self._obj_body].copy(), m.body_inertia[self._obj_body].copy(),
                         m.geom_friction.copy(), m.dof_damping.copy())
        self._perturbed = False
        # the object's coefficients as the pack gives them (PyBullet's), and each other geom's own
        # lateral friction: a contact's coefficients are (own x the object's), see _geom_friction
        self._obj_mu = (scene.obj.friction, float(obj.rolling_friction), float(obj.spinning_friction))
        other = self._gcode != OBJECT
        self._other = other
        self._own_mu = np.where(other, m.geom_friction[:, 0] / max(scene.obj.friction, 1e-12), 0.0)
        self._obj_mu_now = self._obj_mu
        # initial configuration
        for j, q in zip(r.arm_joints, r.initial_arm):
            d.qpos[qadr(j)] = q
        for j, q in r.held_joints:
            d.qpos[qadr(j)] = q
        for j, q in zip(r.gripper_joints, r.gripper_open):
            d.qpos[qadr(j)] = q
        mujoco.mj_forward(m, d)
        self._spec_state = mujoco.mjtState.mjSTATE_INTEGRATION
        self._phase = 0
        self._scan_key = -1
        self._nstep = 0
        self._restored = False
        self._sleep = False  # the settle runs awake: revision 3's settled state
        self._settle()
        self._sleep = bool(st.sleep)
        if self._sleep:
            m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        self._state = np.empty(mujoco.mj_stateSize(m, self._spec_state))
        mujoco.mj_getState(m, d, self._state, self._spec_state)

    # ------------------------------------------------------------------------------------------
    def _settle(self) -> None:
        m, d = self.m, self.d
        spawn_pos = d.qpos[self._obj_qadr:self._obj_qadr + 3].copy()
        spawn_orn = _wxyz_to_xyzw(d.qpos[self._obj_qadr + 3:self._obj_qadr + 7])
        self.step(int(round(self.sim.settle_s / self.sim.time_step)))
        mujoco.mj_forward(m, d)  # contacts and poses of the settled state
        pos = d.xpos[self._obj_body].copy()
        orn = _wxyz_to_xyzw(d.xquat[self._obj_body])
        speed = float(np.linalg.norm(d.qvel[self._obj_dadr:self._obj_dadr + 3]))
        flags = self._flags()
        robot_contact = bool(flags & (_F_ROBOT_OBJ | _F_ROBOT_TABLE))
        self._accept_settled(tuple(pos), tuple(orn), speed, bool(flags & _F_OBJ_TABLE), robot_contact, spawn_pos, spawn_orn)

    # ------------------------------------------------------------------------------------------
    # contacts: one scan per physics state, cached
    def _flags(self) -> int:
        if self._scan_key == self._nstep:
            return self._scan_flags
        d = self.d
        flags = 0
        if d.ncon:
            con = d.contact
            codes = self._gcode[con.geom]
            pc = codes[:, 0] | codes[:, 1]
            self._pc = pc
            flags = int(np.bitwise_or.reduce(_FLAG_OF_PAIR[pc]))
            if flags & _F_ROBOT_ROBOT:  # the self-collision pairs' (inactive) contacts
                flags &= ~_F_ROBOT_ROBOT
                if _self_rows(pc, con.dist).any():
                    flags |= _F_SELF
        self._scan_key, self._scan_flags = self._nstep, flags
        return flags

    # ------------------------------------------------------------------------------------------
    # the backend primitives of PhysicsWorld
    def restore(self) -> None:
        m, d = self.m, self.d
        if self._perturbed:
            mass, inertia, fr, damp = self._nominal
            m.body_mass[self._obj_body] = mass
            m.body_inertia[self._obj_body] = inertia
            m.geom_friction[:] = fr
            m.dof_damping[:] = damp
            self._obj_mu_now = self._obj_mu
            self._perturbed = False
        if self._sleep:  # which trees sleep is not in the state: wake everything, as after the settle
            mujoco.mj_resetData(m, d)
        mujoco.mj_setState(m, d, self._state, self._spec_state)
        self._target[:self._n_arm] = self.robot_spec.initial_arm
        self._target[self._n_arm:self._n_arm + self._n_grip] = self._g_open
        self._phase = 0
        self._nstep += 1  # invalidates the contact cache
        self._restored = True

    def set_arm_targets(self, q: np.ndarray) -> None:
        self._target[:self._n_arm] = q

    def set_gripper_targets(self, q: np.ndarray) -> None:
        self._target[self._n_arm:self._n_arm + self._n_grip] = q

    def step(self, n: int) -> None:
        m, d, k, stride = self.m, self.d, self._k, self._stride
        step = mujoco.mj_step
        while n > 0:
            if self._phase == 0:  # the servo's velocity targets, once per control step
                d.ctrl[:] = (self._target - d.qpos[self._act_q]) * self._inv_tau
            s = min(n, k - self._phase)
            n_mj = (self._phase + s) // stride - self._phase // stride  # MuJoCo steps that end in here
            if n_mj:
                step(m, d, n_mj * self._sub)
            self._phase = (self._phase + s) % k
            n -= s
        self._nstep += 1
        self._restored = False

    def arm_positions(self) -> np.ndarray:
        return self.d.qpos[self._arm_q]

    def ee_pose(self) -> tuple:
        d = self.d
        q = np.empty(4)
        mujoco.mju_mat2Quat(q, d.site_xmat[self._ee_site])
        return d.site_xpos[self._ee_site].copy(), q[[1, 2, 3, 0]]

    def ee_position(self):
        return self.d.site_xpos[self._ee_site]

    def object_position(self) -> tuple:
        return self.d.xpos[self._obj_body].copy()

    def touch_point(self):
        if not self._flags() & _F_TOUCH:
            return None
        d = self.d
        pc = self._pc
        i = int(np.flatnonzero((pc & (TOUCH | OBJECT)) == (TOUCH | OBJECT))[0])
        con = d.contact
        normal, dist, pos = con.frame[i, :3], float(con.dist[i]), con.pos[i]
        g2_is_obj = self._gcode[con.geom[i, 1]] == OBJECT
        # the contact position is midway between the surfaces: the object's surface point
        return pos + (0.5 * dist if g2_is_obj else -0.5 * dist) * normal

    def to_object_frame(self, point_world) -> np.ndarray:
        d, b = self.d, self._obj_body
        R = d.xmat[b].reshape(3, 3)
        return self._obj_irot @ (R.T @ (np.asarray(point_world) - d.xpos[b])) + self._obj_ipos

    def _support(self) -> int:
        """The contact flags, with the object's table and floor contacts also when it sleeps."""
        f = self._flags()
        if self._sleep and self.d.body_awake[self._obj_body] == _ASLEEP:
            # a sleeping object's contacts with the static table and floor are not computed: detect
            # them with sleeping off (contacts only; the next mj_step recomputes d.contact anyway)
            m, d = self.m, self.d
            m.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
            try:
                mujoco.mj_collision(m, d)
            finally:
                m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
            self._scan_key = -1  # d.contact changed: scan it anew
            f = self._flags()
        return f

    def _robot_object_contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows of ``d.contact`` between a robot geom and the object (m,), the robot link of each
        (m,), and whether the object is the contact's second geom (m,) bool."""
        if not self._flags() & _F_ROBOT_OBJ:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, bool)
        rows = np.flatnonzero((self._pc & (ROBOT | OBJECT)) == (ROBOT | OBJECT))
        g = self.d.contact.geom[rows]
        obj_second = self._gcode[g[:, 1]] == OBJECT
        return rows, np.where(obj_second, self._glink[g[:, 0]], self._glink[g[:, 1]]), obj_second

    def object_contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        m, d = self.m, self.d
        rows, links, obj_second = self._robot_object_contacts()
        force = np.zeros((len(rows), 3))
        f6 = np.zeros(6)
        for k, i in enumerate(rows):
            mujoco.mj_contactForce(m, d, int(i), f6)
            f = d.contact.frame[i].reshape(3, 3).T @ f6[:3]  # world frame: the force of geom1 on geom2
            force[k] = f if obj_second[k] else -f
        return links.astype(np.int64), -d.contact.dist[rows].astype(np.float64), force

    def object_velocity(self) -> tuple[np.ndarray, np.ndarray]:
        v = np.zeros(6)
        mujoco.mj_objectVelocity(self.m, self.d, mujoco.mjtObj.mjOBJ_BODY, self._obj_body, v, 0)
        return v[3:].copy(), v[:3].copy()

    @contextlib.contextmanager
    def awake(self):
        if not self._sleep:
            yield
            return
        m, d = self.m, self.d
        m.opt.enableflags &= ~int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        state = np.empty(mujoco.mj_stateSize(m, self._spec_state))
        mujoco.mj_getState(m, d, state, self._spec_state)
        mujoco.mj_resetData(m, d)  # which trees sleep is not in the state: this wakes everything
        mujoco.mj_setState(m, d, state, self._spec_state)
        mujoco.mj_forward(m, d)
        self._nstep += 1
        try:
            yield
        finally:
            m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)

    def object_robot_links(self) -> frozenset[int]:
        return frozenset(int(x) for x in self._robot_object_contacts()[1])

    def object_supported(self) -> bool:
        return bool(self._support() & (_F_OBJ_TABLE | _F_OBJ_PLANE))

    def object_on_table(self) -> bool:
        return bool(self._support() & _F_OBJ_TABLE)

    def robot_table_contact(self) -> bool:
        return bool(self._flags() & _F_ROBOT_TABLE)

    def self_collision(self) -> bool:
        return bool(self._flags() & _F_SELF)

    def self_collision_links(self) -> list[tuple[int, int]]:
        if not self._flags() & _F_SELF:
            return []
        con = self.d.contact
        rows = np.flatnonzero(_self_rows(self._pc, con.dist))
        pairs = (tuple(sorted((int(self._glink[con.geom[i, 0]]), int(self._glink[con.geom[i, 1]])))) for i in rows)
        return list(dict.fromkeys(pairs))

    def apply_perturbation(self, p: Perturbation) -> None:
        m, d = self.m, self.d
        a = self._obj_qadr
        if p.object_offset is not None:
            d.qpos[a:a + 3] += np.asarray(p.object_offset, float)
        if p.object_rotation is not None:
            from scipy.spatial.transform import Rotation

            q = d.qpos[a + 3:a + 7]
            e = Rotation.from_quat(q[[1, 2, 3, 0]]).as_euler("xyz") + np.asarray(p.object_rotation, float)
            d.qpos[a + 3:a + 7] = Rotation.from_euler("xyz", e).as_quat()[[3, 0, 1, 2]]
        if p.changes_dynamics:
            mass, inertia, fr, damp = self._nominal
            st, other, own = self.settings, self._other, self._own_mu[self._other]
            lat, roll, spin = (v if getattr(p, n) is None else float(getattr(p, n)) for v, n in
                               zip(self._obj_mu, ("lateral_friction", "rolling_friction", "spinning_friction")))
            if p.lateral_friction is not None:  # every contact of the object: own x the object's
                m.geom_friction[other, 0] = own * lat
            if st.spin_rolling == "pack":  # PyBullet's combined spinning / rolling coefficients
                if p.spinning_friction is not None:
                    m.geom_friction[other, 1] = st.spin_rolling_scale * own * spin
                if p.rolling_friction is not None:
                    m.geom_friction[other, 2] = st.spin_rolling_scale * own * roll
            self._obj_mu_now = (lat, roll, spin)  # object_dynamics says which of them act
            if p.mass_scale is not None:
                m.body_mass[self._obj_body] = mass * p.mass_scale
                m.body_inertia[self._obj_body] = inertia * p.mass_scale
            self._perturbed = True
        if p.joint_offset is not None:
            if len(p.joint_offset) > self._n_arm:
                raise E2RError(f"perturbation joint_offset has {len(p.joint_offset)} values; robot "
                               f"{self.robot_spec.name!r} has {self._n_arm} arm joints")
            for qa, q0, dq in zip(self._arm_q, self.robot_spec.initial_arm, p.joint_offset):
                d.qpos[qa] = q0 + dq

    def object_dynamics(self) -> tuple[float, float, float, float]:
        """The object's mass and its (PyBullet-sense) lateral, rolling and spinning coefficients in
        force; rolling and spinning are NaN when the settings do not use them (``spin_rolling="fixed"``)."""
        lat, roll, spin = self._obj_mu_now
        if self.settings.spin_rolling != "pack" or self.settings.condim < 6:
            roll = float("nan")
        if self.settings.spin_rolling != "pack" or self.settings.condim < 4:
            spin = float("nan")
        return float(self.m.body_mass[self._obj_body]), float(lat), float(roll), float(spin)

    def step_with_object_force(self, force, n: int) -> None:
        d = self.d
        d.xfrc_applied[self._obj_body, :3] = force
        try:
            self.step(n)
        finally:
            d.xfrc_applied[self._obj_body, :3] = 0.0

    def joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        d, n = self.d, self._n_arm + self._n_grip
        dof = self._act_dof[:n]
        return d.qpos[self._act_q[:n]].copy(), d.qvel[dof].copy()

    def object_pose(self) -> tuple[np.ndarray, np.ndarray]:
        # from the free joint, i.e. the current state (xpos/xquat hold the state before the last step)
        a, q = self._obj_qadr, self.d.qpos
        return q[a:a + 3].copy(), _wxyz_to_xyzw(q[a + 3:a + 7])

    def contact_flags(self) -> tuple[bool, bool, bool, bool]:
        if self._restored:  # restored, not stepped: d.contact is the last rollout's; detect anew
            mujoco.mj_fwdPosition(self.m, self.d)  # derived quantities only; the next mj_step redoes them
            self._restored = False
            self._nstep += 1  # invalidates the caches of the stale contacts
        f = self._support()
        return bool(f & _F_TOUCH), bool(f & _F_ROBOT_OBJ), bool(f & _F_ROBOT_TABLE), bool(f & _F_OBJ_TABLE)

    def mirror_into(self, view) -> None:
        """Copy the robot's joint positions and velocities and the object's pose into the PyBullet
        world ``view`` of the same scene (for drawing; ``view`` is never stepped)."""
        from e2r._pybullet import pb

        m, d = self.m, self.d
        for lk in self.scene_model.robot:
            if lk.joint is not None:
                jid = self.joint_id(lk.index)
                pb.resetJointState(view.robot, lk.index, float(d.qpos[m.jnt_qposadr[jid]]),
                                   float(d.qvel[m.jnt_dofadr[jid]]), physicsClientId=view.cid)
        pos, orn = self.object_pose()
        pb.resetBasePositionAndOrientation(view.obj, pos.tolist(), orn.tolist(), physicsClientId=view.cid)

    def joint_id(self, link: int) -> int:
        """MuJoCo joint id of PyBullet joint ``link``."""
        return mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_JOINT, f"j{link}")

    def version(self) -> str:
        return f"mujoco {mujoco_version()}"

    def close(self) -> None:
        self.m = self.d = None


_F_TOUCH, _F_ROBOT_OBJ, _F_ROBOT_TABLE, _F_OBJ_TABLE, _F_OBJ_PLANE, _F_SELF = 1, 2, 4, 8, 16, 32
_F_ROBOT_ROBOT = 64
_ASLEEP = int(mujoco.mjtSleepState.mjS_ASLEEP) if mujoco is not None else -1
_PAIR_FLAGS = ((TOUCH | OBJECT, _F_TOUCH), (ROBOT | OBJECT, _F_ROBOT_OBJ), (ROBOT | TABLE, _F_ROBOT_TABLE),
               (OBJECT | TABLE, _F_OBJ_TABLE), (OBJECT | PLANE, _F_OBJ_PLANE))
_FLAG_OF_PAIR = np.zeros(32, np.int64)
"""Contact flags of a contact whose two geoms' classes OR to the index."""
for _pc in range(32):
    for _mask, _bit in _PAIR_FLAGS:
        if _pc & _mask == _mask:
            _FLAG_OF_PAIR[_pc] |= _bit
    if _pc & ROBOT and not _pc & (OBJECT | TABLE | PLANE):
        _FLAG_OF_PAIR[_pc] |= _F_ROBOT_ROBOT


def _self_rows(pc: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """(ncon,) bool: the contacts between two robot links (pair classes ``pc``, no object, table or
    floor in them) deeper than :data:`SELF_COLLISION_DEPTH`: a self-collision."""
    return ((pc & (OBJECT | TABLE | PLANE)) == 0) & (dist < -SELF_COLLISION_DEPTH)


def _wxyz_to_xyzw(q) -> np.ndarray:
    q = np.asarray(q, float)
    return q[[1, 2, 3, 0]]
