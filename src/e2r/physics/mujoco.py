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
"""

from __future__ import annotations

import contextlib

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from e2r.errors import AssetError, E2RError
from e2r.physics.perturb import Perturbation
from e2r.physics.base import SELF_COLLISION_DEPTH, PhysicsWorld, hand_links, monitored_pairs
from e2r.assets.specs import ObjectSpec, RobotSpec, SimConfig

try:
    import mujoco
except ImportError:  # pragma: no cover - mujoco is the optional extra e2r[mujoco]
    mujoco = None

PAIR_MARGIN = -1.0
"""m: margin of the self-collision pairs: MuJoCo makes a contact active when it is deeper than its
margin, so no robot-robot contact ever pushes."""
PAIR_GAP = 1.01
"""m: gap of the self-collision pairs: contacts closer than margin + gap (1 cm, as up to revision 2)
are detected, and reported as inactive."""
MESH_SUFFIXES = (".stl", ".obj")
"""Mesh files MuJoCo reads here (PyBullet's cylinders and boxes need no file)."""


@dataclass(frozen=True)
class MuJoCoSettings:
    """MuJoCo's solver and contact settings (chosen by measurement, docs/mujoco.md)."""

    substeps: int = 1
    """MuJoCo steps per physics step of ``SimConfig.time_step`` (MuJoCo's timestep is their ratio)."""
    stride: int = 1
    """Physics steps of ``SimConfig.time_step`` per MuJoCo step (MuJoCo's timestep is ``stride x
    time_step / substeps``); it must divide the robot's ``sim_steps_per_control``. The rollout still
    counts physics steps of ``time_step``: MuJoCo steps at the end of every ``stride`` of them, and
    the state seen in between is the last MuJoCo step's."""
    refsafe: bool = True
    """MuJoCo's refsafe: a solref time constant acts as at least 2 timesteps (off: as given)."""
    integrator: str = "implicitfast"
    cone: str = "elliptic"
    impratio: float = 1.0
    iterations: int = 50
    ls_iterations: int = 20
    noslip_iterations: int = 10
    """Iterations of MuJoCo's no-slip post-processing of friction forces (0: off). Without it a small
    object resting on or squeezed by a few contact points with torsional friction gets spurious spin
    kicks (an apple at rest on the table: 5 rad/s out of nothing with a torsional coefficient of
    0.03 m), which is how the claw lost its grasps in revision 1 (docs/mujoco.md)."""
    tolerance: float = 1e-8
    sleep: bool = True
    """MuJoCo's sleeping (``mjENBL_SLEEP``): a resting object falls asleep and its table contacts are
    not computed until something awake touches it; the robot (actuated) never sleeps. The settle runs
    without it (the same settled state), every restore wakes everything. Physics revision 4 (off:
    revision 3's outcomes)."""
    sleep_tolerance: float = 1e-3
    """MuJoCo's ``sleep_tolerance``: the velocity below which a tree may fall asleep."""
    condim: int = 4
    """Of the object's contacts (with the robot, the table, the floor): 3: sliding friction only;
    4: plus torsional friction (a single contact point then resists spinning, as a PyBullet contact
    patch of several points does); 6: plus rolling friction."""
    spin_rolling: str = "pack"
    """Torsional and rolling coefficients of the object's contacts: "fixed": ``torsional_friction``
    and ``rolling_friction`` on every contact of the object; "pack": PyBullet's combined
    coefficients, the object's ``spinning_friction`` / ``rolling_friction`` times the other body's
    lateral friction (Bullet's ``calculateCombinedSpinningFriction``; the robot's and the table's own
    spinning and rolling friction are 0), times ``spin_rolling_scale``."""
    torsional_friction: float = 0.03
    """m: torsional friction coefficient of robot-object contacts (MuJoCo's unit: torque / normal force)."""
    rolling_friction: float = 0.0
    """m: rolling friction coefficient of robot-object contacts ("fixed", condim 6)."""
    spin_rolling_scale: float = 1.0
    contact_margin: float = 0.0
    """m: MuJoCo margin of robot and object geoms (contacts act from this distance: an inflated hull)."""
    solref: tuple[float, float] = (0.0085, 1.0)
    solimp: tuple[float, float, float, float, float] = (0.9, 0.95, 0.001, 0.5, 2.0)
    """Contacts with the robot: time constant just above MuJoCo's floor of 2 timesteps (softer, the
    default 0.02 s, lets the Allegro palm sink into a pushed mug and shoot it away); MuJoCo's default solimp."""
    support_solref: tuple[float, float] = (0.01, 1.0)
    support_solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.001, 0.5, 2.0)
    """Contacts of the table and the floor: stiffer, so that the 0.9 kg drill stands as in PyBullet."""
    servo_tau_steps: float = 10.0
    """PyBullet's position gain 0.1: the velocity target is (q* - q) / (this x dt)."""
    held_max_velocity: float = 10.0
    """rad/s: velocity cap of held joints (PyBullet's held joints have none; they start on target)."""
    link_damping: float = 0.04
    """1/s: PyBullet's default linear and angular damping of a body, on the object's free joint."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


SETTINGS = MuJoCoSettings()


def mujoco_version() -> str:
    return mujoco.__version__ if mujoco is not None else "not installed"


# ----------------------------------------------------------------------------------------------
# reading the models as PyBullet loads them
@dataclass
class Shape:
    kind: str  # "box", "sphere", "cylinder", "capsule", "mesh"
    size: tuple  # box half-extents / sphere (r,) / cylinder (r, half-length)
    pos: tuple  # in the link's inertial frame
    quat: tuple  # (w, x, y, z)
    file: str | None = None
    scale: tuple = (1.0, 1.0, 1.0)
    vertices: np.ndarray | None = None  # (n, 3), in the shape frame, scaled


@dataclass
class Link:
    index: int  # PyBullet link index (-1: base)
    name: str
    parent: int
    joint: str | None  # "hinge", "slide" or None (fixed)
    pos: tuple  # body (inertial) frame relative to the parent's, (3,)
    quat: tuple  # (w, x, y, z)
    axis: tuple = (0.0, 0.0, 1.0)  # in the body frame
    joint_pos: tuple = (0.0, 0.0, 0.0)  # in the body frame
    range: tuple | None = None
    damping: float = 0.0
    mass: float = 0.0
    inertia: tuple = (0.0, 0.0, 0.0)
    friction: float = 0.5
    link_frame: tuple = ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))  # link frame in the body frame
    shapes: list[Shape] = field(default_factory=list)


@dataclass
class SceneModel:
    robot: list[Link]
    obj: Link
    obj_spawn: tuple  # (pos (3,), quat wxyz) of the object's inertial frame in the world
    obj_inertial: tuple  # (pos, quat xyzw): the object's inertial frame in its model frame
    plane_friction: float
    robot_file: Path
    object_file: Path


def _wxyz(q) -> tuple:
    return (float(q[3]), float(q[0]), float(q[1]), float(q[2]))


def read_obj_groups(path: Path) -> list[np.ndarray]:
    """The vertices (n, 3) used by the faces of each ``o``/``g`` group of a Wavefront OBJ file."""
    verts: list[tuple[float, float, float]] = []
    groups: list[set[int]] = [set()]
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise AssetError(f"cannot read mesh file {path}: {exc}") from None
    for line in text.splitlines():
        if line.startswith("v "):
            parts = line.split()
            verts.append((float(parts[1]), float(parts[2]), float(parts[3])))
        elif line.startswith(("o ", "g ")):
            if groups[-1]:
                groups.append(set())
        elif line.startswith("f "):
            for tok in line.split()[1:]:
                i = int(tok.split("/")[0])
                groups[-1].add(i - 1 if i > 0 else len(verts) + i)
    v = np.array(verts, dtype=np.float64).reshape(-1, 3)
    return [v[sorted(g)] for g in groups if g]


def check_collision_meshes(path: Path, what: str) -> None:
    """Before PyBullet loads ``path`` (a URDF or SDF): every collision mesh file exists and is a
    type MuJoCo reads (:data:`MESH_SUFFIXES`); else one AssetError naming the file and the fix."""
    import xml.etree.ElementTree as ET

    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return  # PyBullet's loader (e2r.assets.packs.check_model) reports an unreadable model
    for col in root.iter("collision"):
        names = [m.get("filename") for m in col.iter("mesh") if m.get("filename")]
        names += [(u.text or "").strip() for u in col.iter("uri")]
        for name in names:
            if not name or name.startswith(("model://", "package://", "http")):
                continue
            if path.suffix.lower() == ".sdf":  # PyBullet reads "/meshes/x" relative to the SDF
                mesh = path.parent / name.lstrip("/")
            else:
                mesh = Path(name) if Path(name).is_absolute() else path.parent / name
            if not mesh.is_file() and Path(name).is_file():
                mesh = Path(name)
            if not mesh.is_file():
                raise AssetError(f"collision mesh file not found: {mesh} ({what}, {path}); put the file there or fix "
                                 "the <mesh filename> of that model")
            if mesh.suffix.lower() not in MESH_SUFFIXES:
                raise AssetError(f"collision mesh {mesh} ({what}, {path}) is a {mesh.suffix or 'suffix-less'} file, which "
                                 "the MuJoCo backend cannot read; convert it to STL or OBJ (e.g. with trimesh) and point "
                                 "the model's <mesh filename> at it")


def read_scene(robot: RobotSpec, obj: ObjectSpec, sim: SimConfig) -> SceneModel:
    """Load robot and object into a throw-away PyBullet client as the PyBullet backend does, and
    read every link back (:class:`Link`)."""
    from e2r._pybullet import pb
    from e2r.physics.pybullet import PyBulletWorld
    from e2r.assets.specs import resolve_model

    w = PyBulletWorld.__new__(PyBulletWorld)
    PhysicsWorld.__init__(w, robot, obj, sim)
    w.cid = pb.connect(pb.DIRECT)
    c = w.cid
    try:
        body = w.robot = w._load_robot()
        ob = w.obj = w._load_object()
        for link, mu in w.robot_spec.link_friction:
            pb.changeDynamics(body, link, lateralFriction=mu, physicsClientId=c)
        n = pb.getNumJoints(body, physicsClientId=c)
        for j in range(n):
            pb.resetJointState(body, j, 0.0, physicsClientId=c)
        links = [_read_link(pb, c, body, j) for j in range(-1, n)]
        # body poses relative to the parent's inertial frame
        world = {j: _com_pose(pb, c, body, j) for j in range(-1, n)}
        for lk in links:
            if lk.index == -1:
                p, q = world[-1]
            else:
                ip, iq = pb.invertTransform(*world[lk.parent])
                p, q = pb.multiplyTransforms(ip, iq, *world[lk.index])
            lk.pos, lk.quat = tuple(p), _wxyz(q)
        objl = _read_link(pb, c, ob, -1)
        op, oq = pb.getBasePositionAndOrientation(ob, physicsClientId=c)
        objl.pos, objl.quat = tuple(op), _wxyz(oq)
        plane = pb.loadURDF(str(resolve_model("pybullet_data", "plane.urdf")), physicsClientId=c)
        plane_mu = pb.getDynamicsInfo(plane, -1, physicsClientId=c)[1]
        return SceneModel(robot=links, obj=objl, obj_spawn=(tuple(op), _wxyz(oq)), obj_inertial=w._obj_inertial,
                          plane_friction=float(plane_mu),
                          robot_file=resolve_model(w.robot_spec.root, w.robot_spec.model),
                          object_file=resolve_model(obj.root, obj.model))
    finally:
        pb.disconnect(c)
        w.cid = None


def _com_pose(pb, c, body, j):
    if j == -1:
        return pb.getBasePositionAndOrientation(body, physicsClientId=c)
    ls = pb.getLinkState(body, j, computeForwardKinematics=1, physicsClientId=c)
    return ls[0], ls[1]


def _read_link(pb, c, body, j) -> Link:
    di = pb.getDynamicsInfo(body, j, physicsClientId=c)
    mass, inertia, ipos, iorn = float(di[0]), tuple(float(x) for x in di[2]), di[3], di[4]
    # the link (URDF) frame expressed in the inertial frame
    lp, lq = pb.invertTransform(ipos, iorn)
    lk = Link(index=j, name="base", parent=-2, joint=None, pos=(0, 0, 0), quat=(1, 0, 0, 0), mass=mass,
              inertia=inertia, friction=float(di[1]), link_frame=(tuple(lp), _wxyz(lq)))
    if j >= 0:
        ji = pb.getJointInfo(body, j, physicsClientId=c)
        lk.name, lk.parent = ji[12].decode(), int(ji[16])
        jtype = ji[2]
        lk.joint = {pb.JOINT_REVOLUTE: "hinge", pb.JOINT_PRISMATIC: "slide", pb.JOINT_FIXED: None}.get(jtype, "bad")
        if lk.joint == "bad":
            raise AssetError(f"joint {ji[1].decode()!r} (type {jtype}) of the robot model cannot be built in MuJoCo: "
                             "only revolute, prismatic and fixed joints are supported; change its type in the model")
        # joint frame = link frame; axis and origin in the inertial (body) frame
        axis = pb.multiplyTransforms((0, 0, 0), lq, tuple(ji[13]), (0, 0, 0, 1))[0]
        lk.axis = tuple(float(x) for x in axis)
        lk.joint_pos = tuple(float(x) for x in lp)
        lo, hi = float(ji[8]), float(ji[9])
        lk.range = (lo, hi) if lo <= hi and lk.joint is not None else None
        lk.damping = float(ji[6])
    for k, s in enumerate(pb.getCollisionShapeData(body, j, physicsClientId=c)):
        gtype, dims, fname, spos, sorn = s[2], s[3], s[4].decode(errors="replace"), s[5], s[6]
        quat = _wxyz(sorn)
        if gtype == pb.GEOM_BOX:
            shape = Shape("box", tuple(0.5 * float(x) for x in dims[:3]), tuple(spos), quat)
        elif gtype == pb.GEOM_SPHERE:
            shape = Shape("sphere", (float(dims[0]),), tuple(spos), quat)
        elif gtype in (pb.GEOM_CYLINDER, pb.GEOM_CAPSULE):
            shape = Shape("cylinder" if gtype == pb.GEOM_CYLINDER else "capsule", (float(dims[1]), 0.5 * float(dims[0])),
                          tuple(spos), quat)
        elif gtype == pb.GEOM_MESH:
            if fname and fname != "unknown_file":
                shape = Shape("mesh", (), tuple(spos), quat, file=fname, scale=tuple(float(x) for x in dims[:3]))
            else:  # a shape PyBullet meshes itself (a URDF cylinder): its hull vertices, in the inertial frame
                nv, verts = pb.getMeshData(body, j, collisionShapeIndex=k, physicsClientId=c)
                if nv < 4:
                    raise AssetError(f"link {lk.name!r} of the robot model: collision shape {k} has no mesh data "
                                     "MuJoCo can use; give it a box, sphere or mesh-file geometry")
                shape = Shape("mesh", (), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), vertices=np.array(verts, np.float64))
        else:
            raise AssetError(f"link {lk.name!r}: collision shape type {gtype} cannot be built in MuJoCo; use a box, "
                             "sphere, cylinder or an STL/OBJ mesh")
        lk.shapes.append(shape)
    return lk


# ----------------------------------------------------------------------------------------------
# composing the MuJoCo model
TOUCH, ROBOT, OBJECT, TABLE, PLANE = 1, 2, 4, 8, 16


def build_spec(model: SceneModel, robot: RobotSpec, obj: ObjectSpec, sim: SimConfig, st: MuJoCoSettings):
    """The ``MjSpec`` of the scene, and the geom classes (name -> TOUCH|ROBOT, OBJECT, TABLE, PLANE).

    The self-collision pairs are explicit pairs that never push (:data:`PAIR_MARGIN`)."""
    spec = mujoco.MjSpec()
    spec.modelname = f"{robot.name}_{obj.name}"
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.balanceinertia = True
    spec.compiler.boundmass = 1e-6
    spec.compiler.boundinertia = 1e-10
    spec.compiler.autolimits = True
    spec.compiler.degree = False  # radians, as PyBullet
    opt = spec.option
    opt.timestep = sim.time_step * st.stride / st.substeps
    opt.gravity = list(sim.gravity)
    opt.integrator = {"implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
                      "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
                      "euler": mujoco.mjtIntegrator.mjINT_EULER}[st.integrator]
    opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if st.cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    opt.impratio = st.impratio
    opt.iterations = st.iterations
    opt.ls_iterations = st.ls_iterations
    opt.noslip_iterations = st.noslip_iterations
    opt.tolerance = st.tolerance
    opt.sleep_tolerance = st.sleep_tolerance  # acts only with the flag, set after the settle
    if not st.refsafe:
        opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)
    f_obj = model.obj.friction
    spin_obj, roll_obj = obj.spinning_friction, obj.rolling_friction
    classes: dict[str, int] = {}
    touch = set(robot.touch_links)
    mesh_count = [0]

    def add_geom(body, name, shape: Shape, where: str, friction: float, code: int):
        g = body.add_geom()
        g.name = name
        g.pos, g.quat = list(shape.pos), list(shape.quat)
        g.condim = st.condim
        support = code in (TABLE, PLANE)
        g.solref = list(st.support_solref if support else st.solref)
        g.solimp = list(st.support_solimp if support else st.solimp)
        g.margin = 0.0 if support else st.contact_margin
        # PyBullet multiplies the two bodies' friction coefficients; MuJoCo takes the geom of higher
        # priority: every geom but the object's has priority 1 and friction (own x object's)
        g.priority = 0 if code == OBJECT else 1
        g.friction = _geom_friction(st, code, friction, f_obj, spin_obj, roll_obj)
        g.contype, g.conaffinity = (2, 3) if code == OBJECT else ((1, 2) if code & ROBOT else (2, 1))
        g.group = 3
        if shape.kind == "plane":
            g.type, g.size = mujoco.mjtGeom.mjGEOM_PLANE, [0, 0, 1]
        elif shape.kind == "box":
            g.type, g.size = mujoco.mjtGeom.mjGEOM_BOX, list(shape.size)
        elif shape.kind == "sphere":
            g.type, g.size = mujoco.mjtGeom.mjGEOM_SPHERE, [shape.size[0], 0, 0]
        elif shape.kind in ("cylinder", "capsule"):
            g.type = mujoco.mjtGeom.mjGEOM_CYLINDER if shape.kind == "cylinder" else mujoco.mjtGeom.mjGEOM_CAPSULE
            g.size = [shape.size[0], shape.size[1], 0]
        else:
            g.type = mujoco.mjtGeom.mjGEOM_MESH
            meshes = []
            if shape.vertices is not None:
                meshes.append((shape.vertices, (1.0, 1.0, 1.0), None))
            else:
                path = Path(shape.file)
                suffix = path.suffix.lower()
                if not path.is_file():
                    raise AssetError(f"mesh file not found: {path} ({where}); MuJoCo needs the collision mesh file "
                                     "PyBullet loaded: put it back next to the model")
                if suffix not in MESH_SUFFIXES:
                    raise AssetError(f"mesh file {path} ({where}) is a {suffix or 'suffix-less'} file, which the MuJoCo "
                                     "backend cannot read; convert it to STL or OBJ (e.g. with trimesh) and point the "
                                     "model's <mesh filename> at it")
                if suffix == ".obj":
                    groups = read_obj_groups(path)
                    if not groups:
                        raise AssetError(f"mesh file {path} ({where}) has no faces; export the collision mesh with faces")
                    meshes += [(v, shape.scale, None) for v in groups]
                else:
                    meshes.append((None, shape.scale, str(path)))
            geoms = [g]
            for k, (verts, scale, file) in enumerate(meshes):
                if k:  # one more geom per extra convex piece, same frame and contact settings
                    g2 = body.add_geom()
                    for attr in ("pos", "quat", "condim", "solref", "solimp", "margin", "priority", "friction",
                                 "contype", "conaffinity", "group", "type"):
                        setattr(g2, attr, getattr(g, attr))
                    g2.name = f"{name}_{k}"
                    geoms.append(g2)
                m = spec.add_mesh()
                m.name = f"mesh{mesh_count[0]}"
                mesh_count[0] += 1
                m.scale = list(scale)
                m.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_CONVEX
                if file is not None:
                    m.file = file
                else:
                    m.uservert = np.asarray(verts, np.float64).ravel().tolist()
                geoms[k].meshname = m.name
            for gg in geoms:
                classes[gg.name] = code
            return
        classes[g.name] = code

    wb = spec.worldbody
    # floor and table
    sc = robot.scene
    fl = wb.add_body()
    fl.name = "floor"
    add_geom(fl, "plane", Shape("plane", (), (0.0, 0.0, sc.floor_z), (1, 0, 0, 0)), "floor",
             model.plane_friction, PLANE)
    tb = wb.add_body()
    tb.name = "table"
    hx, hy = sc.table_half_extents
    ht = sc.table_thickness / 2.0
    top_center_z = sc.top_z - ht
    tb.pos = [sc.table_center_xy[0], sc.table_center_xy[1], top_center_z]
    add_geom(tb, "table_top", Shape("box", (hx, hy, ht), (0, 0, 0), (1, 0, 0, 0)), "table", sc.table_friction, TABLE)
    leg_h = (top_center_z - ht - sc.floor_z) / 2.0
    if leg_h > 0:
        w = sc.leg_half_width
        k = 0
        for sx in (-1, 1):
            for sy in (-1, 1):
                add_geom(tb, f"table_leg{k}", Shape("box", (w, w, leg_h), (sx * (hx - w), sy * (hy - w), -ht - leg_h),
                                                   (1, 0, 0, 0)), "table", sc.table_friction, TABLE)
                k += 1
    # robot: one body per PyBullet link, frame at its inertial frame
    bodies = {}
    where_r = f"robot {robot.name!r}, {model.robot_file}"
    for lk in model.robot:
        parent = wb if lk.index == -1 else bodies[lk.parent]
        b = parent.add_body()
        b.name = f"link{lk.index}" if lk.index >= 0 else "base"
        b.pos, b.quat = list(lk.pos), list(lk.quat)
        b.mass = max(lk.mass, 1e-6)
        b.inertia = [max(x, 1e-10) for x in lk.inertia]
        b.ipos, b.iquat = [0, 0, 0], [1, 0, 0, 0]
        b.explicitinertial = True
        b.gravcomp = 1.0  # PyBullet's stiff servos hold the links' weight; here gravity is compensated
        if lk.joint is not None:
            jt = b.add_joint()
            jt.name = f"j{lk.index}"
            jt.type = mujoco.mjtJoint.mjJNT_HINGE if lk.joint == "hinge" else mujoco.mjtJoint.mjJNT_SLIDE
            jt.axis, jt.pos = list(lk.axis), list(lk.joint_pos)
            jt.damping = [lk.damping, 0.0, 0.0]
            if lk.range is not None:
                jt.limited = mujoco.mjtLimited.mjLIMITED_TRUE
                jt.range = list(lk.range)
        code = ROBOT | (TOUCH if lk.index in touch else 0)
        for k, shape in enumerate(lk.shapes):
            add_geom(b, f"r{lk.index}_{k}", shape, f"{where_r}, link {lk.name!r}", lk.friction, code)
        if lk.index == robot.ee_link:
            s = b.add_site()
            s.name = "ee"
            s.pos, s.quat = list(lk.link_frame[0]), list(lk.link_frame[1])
        bodies[lk.index] = b
    # the object: a free body at its inertial frame
    ob = wb.add_body()
    ob.name = "object"
    ob.pos, ob.quat = list(model.obj_spawn[0]), list(model.obj_spawn[1])
    ob.mass, ob.inertia = model.obj.mass, list(model.obj.inertia)
    ob.ipos, ob.iquat = [0, 0, 0], [1, 0, 0, 0]
    ob.explicitinertial = True
    fj = ob.add_freejoint()
    fj.name = "object_free"
    for k, shape in enumerate(model.obj.shapes):
        add_geom(ob, f"o_{k}", shape, f"object {obj.name!r}, {model.object_file}", model.obj.friction, OBJECT)
    # actuators: velocity servos on arm, gripper and held joints
    acts = []
    r = robot
    for j, f, v in zip(r.arm_joints, r.arm_force, r.arm_max_velocity):
        acts.append((j, f, v))
    for j, f in zip(r.gripper_joints, r.gripper_force):
        acts.append((j, f, r.gripper_max_velocity))
    for j, _ in r.held_joints:
        acts.append((j, r.held_force, st.held_max_velocity))
    by_index = {lk.index: lk for lk in model.robot}
    for j, f, v in acts:
        if j not in by_index or by_index[j].joint is None:
            raise AssetError(f"robot spec {robot.name!r}: joint {j} is not a revolute or prismatic joint of "
                             f"{model.robot_file}; fix 'arm_joints', 'gripper_joints' or 'held_joints'")
        a = spec.add_actuator()
        a.name = f"a{j}"
        a.target = f"j{j}"
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        # force = kv (v* - v) with |v*| <= v_max: a stalled joint pushes with f |v*| / v_max, the pack's
        # force only when its target is v_max tau or more away (PyBullet's motor constraint pushes with up
        # to f whenever it is stalled short of its target: a softer grip here, docs/robustness.md)
        a.set_to_velocity(kv=f / v)
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = [-v, v]
    # self-collision monitor: explicit, never active pairs for the monitored link pairs
    parents = {lk.index: lk.parent for lk in model.robot if lk.index >= 0}
    n_links = len(model.robot) - 1
    geoms_of = {lk.index: [n for n in classes if n.startswith(f"r{lk.index}_")] for lk in model.robot}
    for a_, b_ in monitored_pairs(parents, n_links, robot.ignored_pairs()):
        for ga in geoms_of[a_]:
            for gb in geoms_of[b_]:
                p = spec.add_pair()
                p.geomname1, p.geomname2 = ga, gb
                p.margin, p.gap = PAIR_MARGIN, PAIR_GAP
                p.condim = 1
    return spec, classes


def _geom_friction(st: MuJoCoSettings, code: int, own: float, f_obj: float, spin_obj: float, roll_obj: float) -> list:
    """MuJoCo friction (sliding, torsional, rolling) of a geom of class ``code`` whose own lateral
    friction is ``own``, for an object of lateral / spinning / rolling friction ``f_obj`` / ``spin_obj``
    / ``roll_obj``: the coefficients of its contacts with the object (the geom has the priority)."""
    if code == OBJECT:
        return [own, 0.0, 0.0]
    if st.spin_rolling == "pack":
        k = st.spin_rolling_scale * own
        return [own * f_obj, k * spin_obj, k * roll_obj]
    return [own * f_obj, st.torsional_friction, st.rolling_friction]


def _compile(spec, where: str):
    try:
        return spec.compile()
    except ValueError as exc:
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else repr(exc)
        raise AssetError(f"MuJoCo cannot build {where}: {msg}; check that file (meshes must be closed STL or OBJ "
                         "surfaces with a volume)") from None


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
        self._obj_irot = _quat_xyzw_to_mat(iq)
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
                if (con.dist[(pc & (OBJECT | TABLE | PLANE)) == 0] < -SELF_COLLISION_DEPTH).any():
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

    def object_contacts(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self._flags() & _F_ROBOT_OBJ:
            return np.zeros(0, np.int64), np.zeros(0), np.zeros((0, 3))
        m, d = self.m, self.d
        rows = np.flatnonzero((self._pc & (ROBOT | OBJECT)) == (ROBOT | OBJECT))
        links, depth, force = [], [], []
        f6 = np.zeros(6)
        for i in rows:
            g1, g2 = (int(x) for x in d.contact.geom[i])
            mujoco.mj_contactForce(m, d, int(i), f6)
            frame = d.contact.frame[i].reshape(3, 3)
            f = frame.T @ f6[:3]  # world frame: the force of geom1 on geom2
            obj_second = self._gcode[g2] == OBJECT
            links.append(int(self._glink[g1 if obj_second else g2]))
            depth.append(-float(d.contact.dist[i]))
            force.append(f if obj_second else -f)
        return np.array(links, np.int64), np.array(depth), np.array(force).reshape(-1, 3)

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
        if not self._flags() & _F_ROBOT_OBJ:
            return frozenset()
        geom = self.d.contact.geom
        rows = np.flatnonzero((self._pc & (ROBOT | OBJECT)) == (ROBOT | OBJECT))
        g = geom[rows]
        return frozenset(int(x) for x in np.where(self._gcode[g[:, 0]] == OBJECT, self._glink[g[:, 1]], self._glink[g[:, 0]]))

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
        rows = np.flatnonzero(((self._pc & (OBJECT | TABLE | PLANE)) == 0) & (con.dist < -SELF_COLLISION_DEPTH))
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


def _wxyz_to_xyzw(q) -> np.ndarray:
    q = np.asarray(q, float)
    return q[[1, 2, 3, 0]]


def _quat_xyzw_to_mat(q) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
