"""The robot and the object read as PyBullet loads them (a throw-away DIRECT client): links,
joints, inertia, friction and collision shapes, as a :class:`SceneModel`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from e2r.assets.specs import ObjectSpec, RobotSpec, SimConfig
from e2r.errors import AssetError
from e2r.physics.base import PhysicsWorld
from e2r.physics.mujoco.settings import MESH_SUFFIXES

try:
    import mujoco
except ImportError:  # pragma: no cover - mujoco is the optional extra e2r[mujoco]
    mujoco = None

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
    from e2r.assets.specs import resolve_model
    from e2r.physics.pybullet import PyBulletWorld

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


