"""The ``MjSpec`` of a scene: one MuJoCo body per PyBullet link, meshes, the table and floor, the
velocity servos and the self-collision pairs; the geom classes the world reads contacts by."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from e2r.assets.specs import ObjectSpec, RobotSpec, SimConfig
from e2r.errors import AssetError
from e2r.physics.base import monitored_pairs
from e2r.physics.mujoco.scene import SceneModel, Shape, read_obj_groups
from e2r.physics.mujoco.settings import (
    MESH_SUFFIXES,
    PAIR_GAP,
    PAIR_MARGIN,
    MuJoCoSettings,
)

try:
    import mujoco
except ImportError:  # pragma: no cover - mujoco is the optional extra e2r[mujoco]
    mujoco = None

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


