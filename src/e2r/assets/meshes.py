"""Triangle meshes as numpy arrays: OBJ/STL reading and writing, convex pieces, mass properties of a
solid, triangle areas, area-uniform surface samples. Units are the file's (metres for packs)."""

from __future__ import annotations

import contextlib
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from e2r.errors import AssetError, MetricsError

log = logging.getLogger(__name__)

def read_obj(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray]:
    """Minimal Wavefront OBJ reader -> ``(vertices (v, 3) float64, faces (f, 3) int64)``, 0-based.

    Reads ``v`` and ``f`` lines of every ``o``/``g`` group into one mesh (OBJ indices are global);
    ``f`` entries may be ``a``, ``a/b``, ``a//c`` or ``a/b/c``, with negative (relative) indices;
    polygons are triangulated by a fan from their first vertex. Other lines are ignored. No unit
    conversion nor mesh scale is applied (the URDF's ``scale`` and ``globalScaling`` are the caller's).
    """
    verts: list[list[float]] = []
    faces: list[tuple[int, int, int]] = []
    p = Path(path)
    try:
        text = p.read_text(errors="replace")
    except OSError as exc:
        raise MetricsError(f"cannot read the mesh {p} ({exc.strerror or exc})") from None
    text = text.replace("\\\r\n", " ").replace("\\\n", " ")
    for lineno, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        tok = line.split()
        try:
            if tok[0] == "v":
                verts.append([float(tok[1]), float(tok[2]), float(tok[3])])
            elif tok[0] == "f":
                idx = []
                for t in tok[1:]:
                    i = int(t.split("/", 1)[0])
                    if i == 0:
                        raise ValueError("index 0")
                    i = i - 1 if i > 0 else len(verts) + i
                    if not 0 <= i < len(verts):
                        raise ValueError(f"vertex {t} does not exist yet")
                    idx.append(i)
                if len(idx) < 3:
                    raise ValueError("a face needs 3 vertices")
                faces.extend((idx[0], idx[k], idx[k + 1]) for k in range(1, len(idx) - 1))
        except (ValueError, IndexError) as exc:
            raise MetricsError(f"{p}:{lineno}: bad OBJ line {raw.strip()!r} ({exc})") from None
    v = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    log.debug("read %s: %d vertices, %d triangles", p, len(v), len(f))
    return v, f


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area ``(f,)`` of each triangle (units of ``vertices`` squared)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


def sample_mesh_surface(vertices: np.ndarray, faces: np.ndarray, n: int,
                        rng: np.random.Generator | int | None = None) -> np.ndarray:
    """``n`` points ``(n, 3)`` uniform on the mesh surface (triangles picked with probability
    proportional to their area, then uniform barycentric coordinates)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    area = triangle_areas(v, f)
    total = area.sum()
    if len(f) == 0 or not total > 0:
        raise MetricsError("the mesh has no triangle of positive area")
    rng = np.random.default_rng(rng)
    tri = rng.choice(len(f), size=int(n), p=area / total)
    u, w = rng.random(int(n)), rng.random(int(n))
    flip = u + w > 1.0
    u[flip], w[flip] = 1.0 - u[flip], 1.0 - w[flip]
    a, b, c = v[f[tri, 0]], v[f[tri, 1]], v[f[tri, 2]]
    return a + u[:, None] * (b - a) + w[:, None] * (c - a)


def read_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) float64 and triangles (m, 3) int64 of an OBJ or STL file (polygons fan-split)."""
    path = Path(path)
    if not path.is_file():
        raise AssetError(f"mesh file not found: {path}")
    suffix = path.suffix.lower()
    try:
        if suffix == ".obj":
            v, f = _read_obj(path)
        elif suffix == ".stl":
            v, f = _read_stl(path)
        else:
            raise AssetError(f"mesh {path} must be an .obj or .stl file")
    except (ValueError, IndexError, UnicodeDecodeError) as exc:
        raise AssetError(f"mesh {path} is malformed: {exc}") from None
    if len(v) < 4 or len(f) < 4:
        raise AssetError(f"mesh {path} is malformed: {len(v)} vertices and {len(f)} triangles (need a closed surface)")
    if not np.all(np.isfinite(v)):
        raise AssetError(f"mesh {path} is malformed: non-finite vertex coordinates")
    if f.min() < 0 or f.max() >= len(v):
        raise AssetError(f"mesh {path} is malformed: a face refers to a vertex that does not exist")
    return v, f


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    verts: list[list[float]] = []
    faces: list[list[int]] = []
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            if line.startswith("v "):
                verts.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                idx = []
                for tok in line.split()[1:]:
                    i = int(tok.split("/")[0])
                    idx.append(i - 1 if i > 0 else len(verts) + i)
                faces.extend([idx[0], idx[k], idx[k + 1]] for k in range(1, len(idx) - 1))
    return np.array(verts, np.float64).reshape(-1, 3), np.array(faces, np.int64).reshape(-1, 3)


def _read_stl(path: Path) -> tuple[np.ndarray, np.ndarray]:
    data = path.read_bytes()
    n = int.from_bytes(data[80:84], "little") if len(data) >= 84 else -1
    if n >= 0 and len(data) == 84 + 50 * n:
        rec = np.frombuffer(data[84:], dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), count=n)
        tri = rec["v"].astype(np.float64)
    else:
        text = data.decode("ascii")
        vals = [[float(x) for x in line.split()[1:4]] for line in text.splitlines() if line.strip().startswith("vertex")]
        if len(vals) % 3:
            raise ValueError("ASCII STL with a vertex count that is not a multiple of 3")
        tri = np.array(vals, np.float64).reshape(-1, 3, 3)
    verts, inverse = np.unique(tri.reshape(-1, 3), axis=0, return_inverse=True)
    return verts, inverse.reshape(-1, 3).astype(np.int64)


def write_obj(path: Path, verts: np.ndarray, faces: np.ndarray, header: str = "") -> None:
    """Write a plain OBJ (vertices + triangles)."""
    with open(path, "w") as fh:
        if header:
            fh.write(f"# {header}\n")
        np.savetxt(fh, verts, fmt="v %.6f %.6f %.6f")
        np.savetxt(fh, faces + 1, fmt="f %d %d %d")


def read_pieces(path: Path) -> list[np.ndarray]:
    """Vertices of each ``o`` group of an OBJ file (V-HACD output: one convex piece per group)."""
    pieces: list[list[list[float]]] = []
    with open(path) as fh:
        for line in fh:
            if line.startswith("o ") or (line.startswith("v ") and not pieces):
                pieces.append([])
            if line.startswith("v "):
                pieces[-1].append([float(x) for x in line.split()[1:4]])
    return [np.array(p, np.float64) for p in pieces if len(p) >= 4]


# ----------------------------------------------------------------------------------------------
# mass properties
@dataclass(frozen=True)
class MassProperties:
    """Of a solid of uniform density: ``volume`` (m^3), ``com`` (3,) m, ``inertia`` (3, 3) kg m^2
    about the centre of mass (axes of the mesh frame), for mass ``mass`` (kg)."""

    mass: float
    volume: float
    com: np.ndarray
    inertia: np.ndarray


def _closed_hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Convex hull of ``points`` as (vertices, outward-oriented triangles)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(points)
    except QhullError as exc:
        raise AssetError(f"a convex piece is degenerate (flat or a line): {str(exc).splitlines()[0]}") from None
    tri = hull.simplices.copy()
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), hull.equations[:, :3]) < 0
    tri[flip] = tri[flip][:, ::-1]
    return points, tri


def solid_properties(pieces: list[np.ndarray], mass: float) -> MassProperties:
    """Mass properties of the union of convex ``pieces`` (each (k, 3) vertices, metres) filled at the
    uniform density ``mass / sum of the piece volumes`` (signed tetrahedra; Mirtich-style integrals)."""
    vol = 0.0
    first = np.zeros(3)
    second = np.zeros((3, 3))  # integral of x x^T over the solid (per unit density)
    for pts in pieces:
        v, tri = _closed_hull(pts)
        a, b, c = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
        dv = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0  # tetrahedra (0, a, b, c)
        vol += dv.sum()
        first += (dv[:, None] * (a + b + c)).sum(0) / 4.0
        # integral of x x^T over a tetrahedron with a vertex at the origin
        s = a + b + c
        outer = (np.einsum("ni,nj->nij", a, a) + np.einsum("ni,nj->nij", b, b) + np.einsum("ni,nj->nij", c, c)
                 + np.einsum("ni,nj->nij", s, s))
        second += (dv[:, None, None] * outer).sum(0) / 20.0
    if not vol > 0:
        raise AssetError("the collision pieces enclose no volume")
    rho = mass / vol
    com = first / vol
    cov = rho * second - mass * np.outer(com, com)  # integral of rho (x - com)(x - com)^T
    inertia = np.trace(cov) * np.eye(3) - cov
    return MassProperties(mass=mass, volume=float(vol), com=com, inertia=inertia)


def principal_axes(inertia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments (3,) and a right-handed rotation (3, 3) whose columns are the axes."""
    moments, axes = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1
    return moments, axes


# ----------------------------------------------------------------------------------------------
# pybullet helpers
@contextlib.contextmanager
def _quiet():
    """Send the C-level stdout/stderr (V-HACD's log) to /dev/null."""
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            os.dup2(null.fileno(), 2)
            try:
                yield
            finally:
                try:
                    import ctypes

                    ctypes.CDLL(None).fflush(None)
                except (OSError, AttributeError):  # pragma: no cover
                    pass
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in saved:
            os.close(fd)


def urdf_rpy(rot: np.ndarray) -> np.ndarray:
    """URDF roll, pitch, yaw (``R = Rz(y) Ry(p) Rx(r)``) of the rotation matrix ``rot``. At a pitch of
    +-90 degrees (e.g. the principal axes of a plain box) roll and yaw are not unique: scipy sets the
    yaw to zero, which still gives ``rot``, and warns "Gimbal lock detected": that warning is not shown."""
    import warnings

    from scipy.spatial.transform import Rotation

    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Gimbal lock detected")
        return Rotation.from_matrix(rot).as_euler("xyz")
