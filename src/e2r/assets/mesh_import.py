"""Turn a triangle mesh (.obj or .stl) into an object pack: ``e2r assets import-object``.

The pack (``OUT/objects/<name>/``) holds::

    visual.obj | visual.stl (+ .mtl/textures)   the mesh as given (scaled in the URDF)
    collision.obj                                 convex decomposition (pybullet.vhacd), one ``o`` group per piece
    model.urdf                                    one link; frame on the resting face, below the centre of mass
    object.toml                                   the ObjectSpec (mass, frictions, ...)

Steps: convex decomposition with V-HACD; mass properties of the pieces at uniform density
(``mass`` / total volume; overlaps between pieces are counted twice, a small error for V-HACD
output); a drop on a plane finds the resting pose; the URDF is re-origined so that its frame sits
on the table below the centre of mass, z up, in that pose (spawned with identity orientation, the
object rests as it fell); a second drop checks it. Units: metres, kilograms, kg m^2.

pybullet is imported inside the functions only.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from e2r.assets.meshes import (
    MassProperties,
    _quiet,
    principal_axes,
    read_mesh,
    read_pieces,
    solid_properties,
    write_obj,
)
from e2r.errors import AssetError

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


# ----------------------------------------------------------------------------------------------
# mesh files
def _urdf(name: str, visual: str, scale: float, mesh_xyz, mesh_rpy, props: MassProperties, inertial_xyz,
          inertial_rpy, moments, lateral: float, spinning: float, rolling: float, comment: str) -> str:
    def f(v) -> str:
        return " ".join(f"{x:.9g}" for x in v)

    s = f"{scale:.9g}"
    return f"""<?xml version="1.0"?>
<!-- {comment} -->
<robot name="{name}">
  <link name="base_link">
    <contact>
      <lateral_friction value="{lateral}"/>
      <rolling_friction value="{rolling}"/>
      <spinning_friction value="{spinning}"/>
    </contact>
    <!-- uniform density over the collision pieces; inertial frame = principal axes at the centre of mass -->
    <inertial>
      <origin xyz="{f(inertial_xyz)}" rpy="{f(inertial_rpy)}"/>
      <mass value="{props.mass:.9g}"/>
      <inertia ixx="{moments[0]:.9g}" ixy="0" ixz="0" iyy="{moments[1]:.9g}" iyz="0" izz="{moments[2]:.9g}"/>
    </inertial>
    <visual>
      <origin xyz="{f(mesh_xyz)}" rpy="{f(mesh_rpy)}"/>
      <geometry>
        <mesh filename="{visual}" scale="{s} {s} {s}"/>
      </geometry>
    </visual>
    <collision>
      <origin xyz="{f(mesh_xyz)}" rpy="{f(mesh_rpy)}"/>
      <geometry>
        <mesh filename="collision.obj" scale="{s} {s} {s}"/>
      </geometry>
    </collision>
  </link>
</robot>
"""


def _drop(urdf: Path, z0: float, max_s: float, rest_speed: float) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Drop the model (identity orientation, frame at height ``z0``) on a plane at z = 0 and simulate
    until it rests. Returns the link frame's final position (3,), rotation (3, 3), the speed (m/s)
    and the simulated time (s)."""
    from e2r._pybullet import pb

    c = pb.connect(pb.DIRECT)
    try:
        pb.setPhysicsEngineParameter(fixedTimeStep=1 / 240, numSolverIterations=50, deterministicOverlappingPairs=1,
                                     physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        plane = pb.createMultiBody(0, pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[2, 2, 0.05], physicsClientId=c),
                                   basePosition=[0, 0, -0.05], physicsClientId=c)
        pb.changeDynamics(plane, -1, lateralFriction=0.5, physicsClientId=c)
        try:
            body = pb.loadURDF(str(urdf), [0, 0, z0], flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        except pb.error as exc:
            raise AssetError(f"cannot load the generated {urdf}: {exc}") from None
        local = pb.getDynamicsInfo(body, -1, physicsClientId=c)[3:5]
        inv = pb.invertTransform(*local)
        t, speed, quiet = 0.0, math.inf, 0
        while t < max_s:
            for _ in range(24):
                pb.stepSimulation(physicsClientId=c)
            t += 0.1
            lin, ang = pb.getBaseVelocity(body, physicsClientId=c)
            speed = float(np.linalg.norm(lin))
            quiet = quiet + 1 if speed < rest_speed and np.linalg.norm(ang) < 0.05 else 0
            if quiet >= 5 and t >= 1.0:
                break
        com_pos, com_orn = pb.getBasePositionAndOrientation(body, physicsClientId=c)
        pos, orn = pb.multiplyTransforms(com_pos, com_orn, *inv)
        rot = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)
        return np.array(pos), rot, speed, t
    finally:
        pb.disconnect(c)


# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ImportReport:
    """What :func:`import_object` wrote and measured."""

    folder: Path
    pieces: int
    volume: float
    """m^3 (sum of the convex pieces)."""
    com_height: float
    """m: height of the centre of mass above the resting face."""
    size: tuple[float, float, float]
    """m: extent of the collision pieces in the resting frame (x, y, z)."""
    drop_tilt_deg: float
    """Degrees: tilt of the re-origined model after a second drop at identity orientation."""
    drop_drift: float
    """m: horizontal drift of the re-origined model during that drop."""
    error: object = None
    """:class:`e2r.assets.decompose.CollisionError` of the collision pieces against the mesh (mm)."""


def import_object(
    mesh: str | os.PathLike,
    name: str,
    mass: float,
    scale: float = 1.0,
    out: str | os.PathLike = ".",
    resolution: int = 100_000,
    max_pieces_vertices: int = 64,
    lateral_friction: float = 0.5,
    spinning_friction: float = 0.01,
    rolling_friction: float = 0.001,
    force: bool = False,
    decomposer: str = "vhacd",
    max_pieces: int | None = None,
) -> ImportReport:
    """Make the object pack ``out/objects/<name>/`` from ``mesh`` (OBJ or STL, in mesh units times
    ``scale`` = metres) of ``mass`` kg. ``resolution`` is V-HACD's voxel budget (10,000-16,000,000;
    lower is faster and coarser). ``decomposer`` "coacd" uses CoACD instead of V-HACD, with at most
    ``max_pieces`` pieces (default 32) and a fixed seed. The pieces' error against the mesh is
    measured and recorded in ``collision.toml``. Refuses to overwrite an existing pack unless ``force``.
    Raises AssetError naming the file or the argument at fault."""

    mesh = Path(mesh)
    if not NAME_RE.match(name or ""):
        raise AssetError(f"--name {name!r} is not a valid pack name (letters, digits, '_', '-', '.')")
    if not (isinstance(mass, (int, float)) and math.isfinite(mass) and mass > 0):
        raise AssetError(f"--mass must be a positive number of kg, got {mass}")
    if not (math.isfinite(scale) and scale > 0):
        raise AssetError(f"--scale must be a positive number, got {scale}")
    if not 10_000 <= resolution <= 16_000_000:
        raise AssetError(f"V-HACD resolution must be in [10000, 16000000], got {resolution}")
    if decomposer not in ("vhacd", "coacd"):
        raise AssetError(f"--decomposer must be vhacd or coacd, got {decomposer!r}")
    if max_pieces is not None and decomposer != "coacd":
        raise AssetError("--max-pieces needs --decomposer coacd")
    verts, faces = read_mesh(mesh)
    if decomposer == "coacd":
        from e2r.assets.decompose import coacd_version, convex_decomposition

        coacd_version()  # one line naming the extra, before anything is written
        if max_pieces is not None and (isinstance(max_pieces, bool) or not isinstance(max_pieces, int) or max_pieces < 1):
            raise AssetError(f"--max-pieces must be an integer >= 1, got {max_pieces!r}")
    folder = Path(out) / "objects" / name
    if folder.exists() and any(folder.iterdir()) and not force:
        raise AssetError(f"{folder} already exists; pick another --name, another --out, or pass --force")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise AssetError(f"cannot create {folder}: {exc}") from None

    # visual mesh: the file as given (with the .mtl and textures an OBJ names)
    visual = "visual" + mesh.suffix.lower()
    shutil.copyfile(mesh, folder / visual)
    if mesh.suffix.lower() == ".obj":
        _copy_materials(mesh, folder)

    # convex decomposition, in mesh units (the URDF scales it)
    if decomposer == "coacd":
        from e2r.assets.decompose import write_pieces

        cpieces = convex_decomposition(verts, faces, max_pieces or 32)
        write_pieces(folder / "collision.obj", cpieces, "CoACD pieces")
    else:
        _vhacd(folder, verts, faces, resolution, max_pieces_vertices)
    pieces = read_pieces(folder / "collision.obj") if (folder / "collision.obj").is_file() else []
    if not pieces:
        raise AssetError(f"{decomposer} produced no convex piece for {mesh}; is it a closed surface?")
    how = f"CoACD (at most {max_pieces or 32} pieces, seed 0)" if decomposer == "coacd" else f"V-HACD (resolution {resolution})"
    _prepend(folder / "collision.obj", f"{name}: {how} of {mesh.name}, {len(pieces)} convex pieces (one 'o' group each)")
    from e2r.assets.decompose import collision_error

    err = collision_error((verts * scale, faces), [p * scale for p in pieces])
    (folder / "collision.toml").write_text(
        "# How collision.obj was made (e2r assets import-object) and its error against the mesh:\n"
        "# a sampled two-sided surface distance, millimetres (see e2r/assets/decompose.py).\n"
        f'decomposer = "{decomposer}"\nvisual = "{"visual" + mesh.suffix.lower()}"\npieces = {len(pieces)}\n\n[error]\n'
        + err.toml_body())
    scaled = [p * scale for p in pieces]
    props = solid_properties(scaled, float(mass))
    moments, axes = principal_axes(props.inertia)

    from e2r.assets.meshes import urdf_rpy as rpy  # URDF rpy: R = Rz(y) Ry(p) Rx(r)

    allv = np.vstack(scaled)
    comment = f"{name}: imported by e2r from {mesh.name}, scale {scale:g}, mass {mass:g} kg"
    # 1) drop the model in its mesh frame to find a resting pose
    urdf = folder / "model.urdf"
    urdf.write_text(_urdf(name, visual, scale, (0, 0, 0), (0, 0, 0), props, props.com, rpy(axes), moments,
                          lateral_friction, spinning_friction, rolling_friction, comment))
    pos, rot, speed, _ = _drop(urdf, 0.01 - allv[:, 2].min(), max_s=10.0, rest_speed=5e-3)
    if speed > 5e-3:
        raise AssetError(f"{mesh} does not come to rest when dropped on a plane (speed {speed:.3g} m/s after 10 s); "
                         "check --scale and --mass, and that the mesh is a closed solid")
    # 2) re-origin: frame on the resting face, right below the centre of mass, z up (world axes)
    world_v = allv @ rot.T + pos
    com_w = rot @ props.com + pos
    origin = np.array([com_w[0], com_w[1], world_v[:, 2].min()])
    mesh_xyz = pos - origin
    urdf.write_text(_urdf(name, visual, scale, mesh_xyz, rpy(rot), props, com_w - origin, rpy(rot @ axes), moments,
                          lateral_friction, spinning_friction, rolling_friction,
                          comment + "; frame on the resting face below the centre of mass, z up"))
    size = tuple(float(x) for x in np.ptp(world_v, axis=0))
    # 3) check: spawned with identity orientation just above a plane, it stays as it is
    pos2, rot2, speed2, _ = _drop(urdf, 0.005, max_s=3.0, rest_speed=5e-3)
    tilt = math.degrees(math.acos(np.clip(rot2[2, 2], -1.0, 1.0)))
    drift = float(np.linalg.norm(pos2[:2]))
    if speed2 > 5e-3 or tilt > 10.0:
        raise AssetError(f"{mesh}: the re-origined model does not rest upright (tilt {tilt:.1f} deg, speed "
                         f"{speed2:.3g} m/s); the mesh may have no stable face at this scale")
    desc = (f"{mesh.name} imported by e2r assets import-object: {mass:g} kg, scale {scale:g}, "
            f"{len(pieces)} convex pieces, {size[0] * 100:.1f} x {size[1] * 100:.1f} x {size[2] * 100:.1f} cm")
    (folder / "object.toml").write_text(
        f"""# Object pack made by `e2r assets import-object` (see docs/assets.md). Units: m, kg.
# Mass properties: uniform density over the {len(pieces)} V-HACD pieces, volume {props.volume * 1e6:.1f} cm^3,
# centre of mass {float(com_w[2] - origin[2]) * 100:.2f} cm above the resting face.
name = "{name}"
description = "{desc}"
model = "model.urdf"            # relative to this folder (root = "pack")
use_inertia_from_file = true    # the URDF's mass and inertia
lateral_friction = {lateral_friction}
spinning_friction = {spinning_friction}
rolling_friction = {rolling_friction}
yaw = 0.0
spawn_height = 0.005
""")
    return ImportReport(folder=folder, pieces=len(pieces), volume=props.volume, com_height=float(com_w[2] - origin[2]),
                        size=size, drop_tilt_deg=tilt, drop_drift=drift, error=err)


def _vhacd(folder: Path, verts: np.ndarray, faces: np.ndarray, resolution: int, max_vertices: int) -> None:
    """V-HACD (pybullet.vhacd) of the mesh into ``folder/collision.obj``."""
    from e2r._pybullet import pb

    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "input.obj"
        write_obj(src, verts, faces)
        with _quiet():
            pb.vhacd(str(src), str(folder / "collision.obj"), str(Path(tmp) / "vhacd.log"), resolution=int(resolution),
                     maxNumVerticesPerCH=int(max_vertices))


def _prepend(path: Path, line: str) -> None:
    text = path.read_text()
    path.write_text(f"# {line}\n{text}")


def _copy_materials(mesh: Path, folder: Path) -> None:
    """Copy the .mtl files an OBJ names (``mtllib``) and the textures they name, if present."""
    with open(mesh, encoding="utf-8", errors="replace") as fh:
        libs = [line.split(None, 1)[1].strip() for line in fh if line.startswith("mtllib ")]
    for lib in libs:
        src = mesh.parent / lib
        if not src.is_file() or Path(lib).is_absolute() or ".." in Path(lib).parts:
            continue
        (folder / lib).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, folder / lib)
        with open(src, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                parts = line.split()
                if parts and parts[0].lower().startswith("map_") and len(parts) > 1:
                    tex = parts[-1]
                    if (mesh.parent / tex).is_file() and not Path(tex).is_absolute() and ".." not in Path(tex).parts:
                        (folder / tex).parent.mkdir(parents=True, exist_ok=True)
                        shutil.copyfile(mesh.parent / tex, folder / tex)
