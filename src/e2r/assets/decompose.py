"""Convex decomposition of an object's collision geometry, and its error against the visual mesh.

``e2r assets decompose PACK --max-pieces N`` and ``e2r assets import-object`` use CoACD
(``coacd`` on PyPI, the ``decompose`` extra; Wei et al., "Approximate Convex Decomposition for 3D
Meshes with Collision-Aware Concavity and Tree Search", SIGGRAPH 2022), run with a fixed seed so
that the same mesh and settings give the same pieces.

The error of a collision geometry (a union of convex pieces) against the visual mesh is a sampled,
two-sided surface distance (metres here, millimetres in the records):

* *visual -> collision*: points sampled uniformly (by area) on the visual surface; the distance of
  each to the union of the pieces (0 inside a piece): where the collision misses the object;
* *collision -> visual*: points sampled on the pieces' hull surfaces, those strictly inside another
  piece dropped (so only the union's boundary counts); the distance of each to the visual surface:
  where the collision adds material (a filled cup cavity or a closed handle hole shows up here).

The two sets are pooled for ``mean`` and ``max``. Distances are exact point-to-triangle distances
(nearest triangles found through a k-d tree of triangle centroids). Nothing here imports pybullet.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from e2r.errors import AssetError

DEFAULT_SEED = 0
"""Seed of CoACD and of the surface sampling: fixed, so a decomposition is reproducible."""
DEFAULT_SAMPLES = 20_000
"""Surface points per direction for the error."""


# ----------------------------------------------------------------------------------------------
# geometry
def hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Convex hull of ``points`` (k, 3): vertices (h, 3), outward triangles (t, 3) and the face
    planes (t, 4) ``n . x + d <= 0`` inside (unit normals)."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        ch = ConvexHull(np.asarray(points, np.float64))
    except QhullError as exc:
        raise AssetError(f"a convex piece is degenerate (flat or a line): {str(exc).splitlines()[0]}") from None
    v = ch.points[ch.vertices]
    remap = -np.ones(len(ch.points), np.int64)
    remap[ch.vertices] = np.arange(len(ch.vertices))
    tri = remap[ch.simplices]
    a, b, c = v[tri[:, 0]], v[tri[:, 1]], v[tri[:, 2]]
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), ch.equations[:, :3]) < 0
    tri[flip] = tri[flip][:, ::-1]
    return v, tri, ch.equations


def sample_surface(verts: np.ndarray, faces: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points (n, 3) uniformly distributed by area on the triangles ``faces`` of ``verts``
    (:func:`e2r.assets.meshes.sample_mesh_surface`, raising AssetError instead of MetricsError)."""
    from e2r.assets.meshes import sample_mesh_surface
    from e2r.errors import MetricsError

    try:
        return sample_mesh_surface(verts, faces, n, rng)
    except MetricsError:
        raise AssetError("the mesh has no surface area") from None


def _point_triangle_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance (n,) of each point p[i] to the triangle (a[i], b[i], c[i]) (Ericson, RTCD 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = np.where(denom != 0, vb / denom, 0.0)
        w = np.where(denom != 0, vc / denom, 0.0)
        q = a + ab * v[:, None] + ac * w[:, None]  # interior (overwritten by the region tests below)
        # edge regions
        t_ab = np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0)
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
        q[m] = a[m] + t_ab[m, None] * ab[m]
        t_ac = np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0)
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
        q[m] = a[m] + t_ac[m, None] * ac[m]
        t_bc = np.where((d4 - d3) + (d5 - d6) != 0, (d4 - d3) / ((d4 - d3) + (d5 - d6)), 0.0)
        m = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
        q[m] = b[m] + t_bc[m, None] * (c[m] - b[m])
    # vertex regions
    m = (d1 <= 0) & (d2 <= 0)
    q[m] = a[m]
    m = (d3 >= 0) & (d4 <= d3)
    q[m] = b[m]
    m = (d6 >= 0) & (d5 <= d6)
    q[m] = c[m]
    return np.linalg.norm(p - q, axis=1)


def surface_distance(points: np.ndarray, verts: np.ndarray, faces: np.ndarray, k: int = 24) -> np.ndarray:
    """Distance (n,) of each point to the triangle surface ``(verts, faces)``: the minimum over the
    ``k`` triangles with the nearest centroids, widened until a triangle's bounding sphere cannot
    beat the best distance found (so the answer is exact)."""
    from scipy.spatial import cKDTree

    a, b, c = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    centroid = (a + b + c) / 3.0
    radius = np.max(np.linalg.norm(np.stack([a, b, c]) - centroid, axis=2), axis=0)
    rmax = float(radius.max())
    tree = cKDTree(centroid)
    k = min(k, len(faces))
    dc, idx = tree.query(points, k=k)
    dc, idx = dc.reshape(len(points), k), idx.reshape(len(points), k)
    best = np.full(len(points), np.inf)
    for j in range(k):
        t = idx[:, j]
        best = np.minimum(best, _point_triangle_distance(points, a[t], b[t], c[t]))
    # a triangle farther than the k-th centroid could still be nearer if it is large: check those
    unsure = np.nonzero(best > dc[:, -1] - rmax)[0]
    for i in unsure:
        cand = np.array(tree.query_ball_point(points[i], best[i] + rmax), np.int64)
        if len(cand):
            pi = np.repeat(points[i][None], len(cand), axis=0)
            best[i] = min(best[i], float(_point_triangle_distance(pi, a[cand], b[cand], c[cand]).min()))
    return best


@dataclass(frozen=True)
class CollisionError:
    """Sampled surface distance between a collision geometry and the visual mesh, millimetres."""

    mean_mm: float
    """Mean over both directions pooled."""
    max_mm: float
    """Maximum over both directions."""
    visual_to_collision_mean_mm: float
    visual_to_collision_max_mm: float
    collision_to_visual_mean_mm: float
    collision_to_visual_max_mm: float
    samples: int
    """Points per direction."""
    seed: int

    def to_dict(self) -> dict:
        return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in asdict(self).items()}

    def toml_body(self) -> str:
        """The ``key = value`` lines of the ``[error]`` table of ``collision.toml``."""
        return "".join(f"{k} = {v!r}\n" for k, v in self.to_dict().items())


def collision_error(visual: tuple[np.ndarray, np.ndarray], pieces: list[np.ndarray], samples: int = DEFAULT_SAMPLES,
                    seed: int = DEFAULT_SEED) -> CollisionError:
    """The error of the union of convex ``pieces`` (each (k, 3) vertices, metres) against the
    ``visual`` surface ``(vertices (v, 3), faces (f, 3))`` in the same frame (see the module doc)."""
    if not pieces:
        raise AssetError("no convex piece to measure")
    rng = np.random.default_rng(seed)
    vv, vf = visual
    hulls = [hull(p) for p in pieces]
    # one triangle soup of every hull, and the pieces' half-space tests
    offs = np.cumsum([0] + [len(h[0]) for h in hulls])
    hv = np.vstack([h[0] for h in hulls])
    hf = np.vstack([h[1] + o for h, o in zip(hulls, offs)])

    def inside(points: np.ndarray, tol: float) -> np.ndarray:
        """(n, pieces) bool: strictly inside piece j (by more than ``tol`` metres)."""
        out = np.zeros((len(points), len(hulls)), bool)
        for j, (_, _, eq) in enumerate(hulls):
            out[:, j] = np.all(points @ eq[:, :3].T + eq[:, 3] < -tol, axis=1)
        return out

    # visual -> collision
    pv = sample_surface(vv, vf, samples, rng)
    d_vc = surface_distance(pv, hv, hf)
    d_vc[inside(pv, 0.0).any(axis=1)] = 0.0
    # collision -> visual, on the union's boundary only
    pc = sample_surface(hv, hf, samples, rng)
    pc = pc[~inside(pc, 1e-6).any(axis=1)]  # a point on piece j is never strictly inside piece j
    d_cv = surface_distance(pc, vv, vf) if len(pc) else np.zeros(1)
    both = np.concatenate([d_vc, d_cv]) * 1e3
    return CollisionError(mean_mm=float(both.mean()), max_mm=float(both.max()),
                          visual_to_collision_mean_mm=float(d_vc.mean() * 1e3), visual_to_collision_max_mm=float(d_vc.max() * 1e3),
                          collision_to_visual_mean_mm=float(d_cv.mean() * 1e3), collision_to_visual_max_mm=float(d_cv.max() * 1e3),
                          samples=int(samples), seed=int(seed))


# ----------------------------------------------------------------------------------------------
# CoACD
def coacd_version() -> str:
    """The installed CoACD version; AssetError (naming the extra) when it is not installed.

    pybullet is loaded first: CoACD's library carries V-HACD symbols of its own, and when it is
    loaded before pybullet, pybullet's V-HACD (``e2r assets import-object``) then writes no convex
    piece in that process (measured: the duck of pybullet_data gives a 9-byte file)."""
    try:
        from importlib.metadata import version

        from e2r._pybullet import pb  # noqa: F401  (before coacd: see above)
        import coacd  # noqa: F401
    except ImportError:
        raise AssetError("convex decomposition needs CoACD: pip install 'e2r[decompose]' (or pip install coacd==1.0.14)") from None
    return version("coacd")


def convex_decomposition(verts: np.ndarray, faces: np.ndarray, max_pieces: int, threshold: float = 0.05,
                         seed: int = DEFAULT_SEED, preprocess_resolution: int = 50) -> list[np.ndarray]:
    """Convex pieces (each (k, 3) vertices, the mesh's units) of the triangle mesh ``(verts, faces)``
    by CoACD with at most ``max_pieces`` pieces (CoACD merges pieces down to it) and concavity
    ``threshold`` (0.01-1, relative to the mesh's size; smaller is finer). Deterministic: CoACD's
    random tree search is seeded with ``seed``."""
    if isinstance(max_pieces, bool) or not isinstance(max_pieces, int) or max_pieces < 1:
        raise AssetError(f"--max-pieces must be an integer >= 1, got {max_pieces!r}")
    if not 0.01 <= threshold <= 1.0:
        raise AssetError(f"--threshold must be in [0.01, 1], got {threshold}")
    coacd_version()
    import coacd

    from e2r.assets.meshes import _quiet

    coacd.set_log_level("error")
    mesh = coacd.Mesh(np.asarray(verts, np.float64), np.asarray(faces, np.int64))
    try:
        with _quiet():
            parts = coacd.run_coacd(mesh, threshold=float(threshold), max_convex_hull=int(max_pieces), seed=int(seed),
                                    preprocess_resolution=int(preprocess_resolution))
    except Exception as exc:  # CoACD raises RuntimeError (or worse) on meshes it cannot handle
        raise AssetError(f"CoACD could not decompose the mesh: {exc}") from None
    pieces = [np.asarray(v, np.float64) for v, _ in parts if len(v) >= 4]
    if not pieces:
        raise AssetError("CoACD produced no convex piece; is the mesh a closed surface?")
    return pieces


def write_pieces(path, pieces: list[np.ndarray], header: str) -> None:
    """An OBJ file with one ``o piece_<i>`` group per convex piece (its hull triangles)."""
    lines = [f"# {header}"]
    base = 1
    for i, p in enumerate(pieces):
        v, tri, _ = hull(p)
        lines.append(f"o piece_{i}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v]
        lines += [f"f {a + base} {b + base} {c + base}" for a, b, c in tri]
        base += len(v)
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")


# ----------------------------------------------------------------------------------------------
# packs
RECORD_FILE = "collision.toml"
"""Written next to ``collision.obj``: how it was made and its error against the visual mesh."""


@dataclass(frozen=True)
class DecomposeReport:
    """What :func:`decompose_pack` wrote and measured."""

    folder: object
    pieces: int
    error: CollisionError
    mass: float
    volume: float
    """m^3, sum of the pieces."""


def _urdf_parts(urdf):
    """(tree, link, visual element, visual mesh element) of a one-link object URDF; AssetError
    naming the file when there is no ``<visual>`` mesh."""
    import xml.etree.ElementTree as ET

    try:
        tree = ET.parse(urdf, parser=ET.XMLParser(target=ET.TreeBuilder(insert_comments=True)))
    except ET.ParseError as exc:
        raise AssetError(f"{urdf} is not valid XML ({exc})") from None
    except OSError as exc:
        raise AssetError(f"cannot read {urdf}: {exc}") from None
    link = tree.getroot().find("link")
    for vis in (link.findall("visual") if link is not None else []):
        mesh = vis.find("geometry/mesh")
        if mesh is not None and mesh.get("filename", "").lower().endswith((".obj", ".stl")):
            return tree, link, vis, mesh
    raise AssetError(f"{urdf} has no <visual> .obj/.stl mesh to decompose: the collision geometry is derived from "
                     "the visual mesh; add one (or make the pack with e2r assets import-object)")


def _origin(el) -> tuple[np.ndarray, np.ndarray]:
    o = el.find("origin") if el is not None else None
    xyz = np.array([float(x) for x in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
    rpy = np.array([float(x) for x in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()])
    return xyz, rpy


def decompose_pack(folder, max_pieces: int | None, threshold: float = 0.05, seed: int = DEFAULT_SEED,
                   samples: int = DEFAULT_SAMPLES, preprocess_resolution: int = 50, method: str = "coacd",
                   cup: dict | None = None, inertia_axes: str = "principal") -> DecomposeReport:
    """Re-derive the collision geometry of the object pack in ``folder`` (``object.toml`` +
    ``model.urdf``) from its visual mesh: with CoACD (``method="coacd"``,
    :func:`convex_decomposition`, at most ``max_pieces``) or, for a cup-like object, by cutting it
    into sectors, bands and handle wedges (``method="cup"``, :func:`cup_decomposition` with the
    keyword arguments ``cup``; ``max_pieces``, if given, is an upper bound checked). Writes
    ``collision.obj`` (one ``o`` group per piece), points the URDF's ``<collision>`` at it with the
    visual's origin and scale, recomputes the inertial (uniform density over the pieces, the URDF's
    mass kept; ``inertia_axes="principal"``: the inertial frame on the principal axes, ``"object"``:
    on the object's axes, rpy 0, products of inertia dropped, as the shipped YCB packs) and writes
    the record ``collision.toml`` (settings, piece count, error in mm). Comments before the URDF's
    root element (attribution) are kept."""
    import xml.etree.ElementTree as ET
    from pathlib import Path

    from scipy.spatial.transform import Rotation

    from e2r.assets.meshes import principal_axes, read_mesh, solid_properties, urdf_rpy
    from e2r.assets.packs import OBJECT_FILE, read_toml

    folder = Path(folder)
    if not (folder / OBJECT_FILE).is_file():
        raise AssetError(f"{folder} is not an object pack (no {OBJECT_FILE})")
    spec = read_toml(folder / OBJECT_FILE)
    model = spec.get("model", "model.urdf")
    if spec.get("root", "pack") != "pack" or not str(model).lower().endswith(".urdf"):
        raise AssetError(f"{folder / OBJECT_FILE}: decompose needs a pack whose model is a URDF in the pack folder "
                         f"(root = \"pack\"), got root {spec.get('root')!r}, model {model!r}")
    urdf = folder / model
    tree, link, vis, vmesh = _urdf_parts(urdf)
    vpath = urdf.parent / vmesh.get("filename")
    if not vpath.is_file():
        raise AssetError(f"{urdf}: visual mesh not found: {vpath}")
    scale = np.array([float(x) for x in vmesh.get("scale", "1 1 1").split()])
    verts, faces = read_mesh(vpath)
    if method == "cup":
        if max_pieces is not None and (isinstance(max_pieces, bool) or not isinstance(max_pieces, int) or max_pieces < 1):
            raise AssetError(f"--max-pieces must be an integer >= 1, got {max_pieces!r}")
        opts = dict(cup or {})
        pieces, frame = cup_decomposition(verts, faces, **opts)
        if max_pieces is not None and len(pieces) > max_pieces:
            raise AssetError(f"the cup decomposition has {len(pieces)} pieces, more than --max-pieces {max_pieces}: use fewer "
                             "--sectors or --handle-segments")
        made = (f"e2r cup decomposition of {vpath.name} ({', '.join(f'{k} {v}' for k, v in _cup_settings(opts).items())})")
        settings = "".join(f"{k} = {_toml_value(v)}\n" for k, v in _cup_settings(opts).items())
        settings += (f"axis_xy = {_toml_value(list(frame.centre))}\nwall_radius = {frame.radius:.6g}\n"
                     + (f"handle = {_toml_value(list(frame.handle))}  # azimuth rad, hole centre's distance from the axis, height\n"
                        if frame.handle else ""))
        head = f'decomposer = "cup"\nversion = "e2r.assets.decompose.cup_decomposition"\nvisual = "{vmesh.get("filename")}"\n'
    elif method == "coacd":
        if max_pieces is None:
            raise AssetError("--max-pieces is needed with CoACD")
        pieces = convex_decomposition(verts, faces, max_pieces, threshold=threshold, seed=seed,
                                      preprocess_resolution=preprocess_resolution)
        version = coacd_version()
        made = f"CoACD {version} of {vpath.name} (max_convex_hull {max_pieces}, threshold {threshold:g}, seed {seed})"
        head = f'decomposer = "coacd"\nversion = "{version}"\nvisual = "{vmesh.get("filename")}"\n'
        settings = f"max_pieces = {max_pieces}\nthreshold = {threshold!r}\nseed = {seed}\npreprocess_resolution = {preprocess_resolution}\n"
    else:
        raise AssetError(f"--method must be coacd or cup, got {method!r}")
    err = collision_error((verts * scale, faces), [p * scale for p in pieces], samples=samples, seed=seed)
    write_pieces(folder / "collision.obj", pieces,
                 f"{folder.name}: {made}, {len(pieces)} convex pieces (one 'o' group each); error vs the visual mesh: "
                 f"mean {err.mean_mm:.2f} mm, max {err.max_mm:.2f} mm")
    # <collision>: the new file, placed and scaled as the visual
    for col in link.findall("collision"):
        link.remove(col)
    col = ET.SubElement(link, "collision")
    xyz, rpy = _origin(vis)
    ET.SubElement(col, "origin", xyz=" ".join(f"{v:.9g}" for v in xyz), rpy=" ".join(f"{v:.9g}" for v in rpy))
    ET.SubElement(ET.SubElement(col, "geometry"), "mesh", filename="collision.obj", scale=vmesh.get("scale", "1 1 1"))
    # <inertial>: uniform density over the pieces, in the link frame
    inertial = link.find("inertial")
    mass_el = inertial.find("mass") if inertial is not None else None
    if mass_el is None:
        raise AssetError(f"{urdf} has no <inertial><mass>: the pack needs its mass")
    mass = float(mass_el.get("value"))
    rot = Rotation.from_euler("xyz", rpy).as_matrix()
    props = solid_properties([(p * scale) @ rot.T + xyz for p in pieces], mass)
    inertial.clear()
    if inertia_axes == "object":  # the object's axes (rpy 0), as the shipped YCB packs: products of inertia dropped
        I = props.inertia
        inertial.append(ET.Comment(
            f" uniform density over the {len(pieces)} collision pieces (e2r assets decompose); about the centre of mass, "
            "axes parallel to the object frame (rpy=0 keeps PyBullet's base/COM frame aligned with the object frame); "
            f"products of inertia dropped: ixy={I[0, 1]:.4e} ixz={I[0, 2]:.4e} iyz={I[1, 2]:.4e} kg m^2 "))
        ET.SubElement(inertial, "origin", xyz=" ".join(f"{v:.9g}" for v in props.com), rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=f"{mass:.9g}")
        ET.SubElement(inertial, "inertia", ixx=f"{I[0, 0]:.9g}", ixy="0", ixz="0", iyy=f"{I[1, 1]:.9g}", iyz="0",
                      izz=f"{I[2, 2]:.9g}")
    elif inertia_axes == "principal":
        moments, axes = principal_axes(props.inertia)
        inertial.append(ET.Comment(f" uniform density over the {len(pieces)} collision pieces (e2r assets decompose); "
                                   "inertial frame = principal axes at the centre of mass "))
        ET.SubElement(inertial, "origin", xyz=" ".join(f"{v:.9g}" for v in props.com),
                      rpy=" ".join(f"{v:.9g}" for v in urdf_rpy(axes)))
        ET.SubElement(inertial, "mass", value=f"{mass:.9g}")
        ET.SubElement(inertial, "inertia", ixx=f"{moments[0]:.9g}", ixy="0", ixz="0", iyy=f"{moments[1]:.9g}", iyz="0",
                      izz=f"{moments[2]:.9g}")
    else:
        raise AssetError(f"--inertia-axes must be principal or object, got {inertia_axes!r}")
    # comments on the inertia that the new one replaces
    for el in list(link):
        if callable(el.tag) and "nertia" in (el.text or ""):
            link.remove(el)
    ET.indent(tree, "  ")
    original = urdf.read_text()
    prolog = original[:original.find("<robot")] if "<robot" in original else ""
    prolog = prolog[prolog.find("?>") + 2:] if "?>" in prolog else prolog
    urdf.write_text('<?xml version="1.0"?>\n' + (prolog.strip() + "\n" if prolog.strip() else "")
                    + ET.tostring(tree.getroot(), encoding="unicode") + "\n")
    (folder / RECORD_FILE).write_text(
        "# How collision.obj was made (e2r assets decompose) and its error against the visual mesh:\n"
        "# a sampled two-sided surface distance, millimetres (see e2r/assets/decompose.py).\n"
        + head + settings
        + f"pieces = {len(pieces)}\nhull_vertices = {sum(len(hull(p)[0]) for p in pieces)}\nvolume_cm3 = {props.volume * 1e6:.3f}\n\n[error]\n"
        + err.toml_body())
    # the spec's description names the piece count
    import re

    text = (folder / OBJECT_FILE).read_text()
    text = re.sub(r"\d+ convex pieces?( \(a box\))?", f"{len(pieces)} convex piece{'s' if len(pieces) != 1 else ''}", text, count=1)
    (folder / OBJECT_FILE).write_text(text)
    return DecomposeReport(folder=folder, pieces=len(pieces), error=err, mass=mass, volume=props.volume)


CUP_DEFAULTS = {"sectors": 8, "z_cuts": (), "handle_segments": 8, "handle_tolerance": 0.0035, "top_band": None,
                "phase": 0.5, "handle_margin": 0.001, "overlap": 0.0005}
"""The keyword arguments of :func:`cup_decomposition` and their defaults (recorded in collision.toml)."""


def _cup_settings(opts: dict) -> dict:
    unknown = set(opts) - set(CUP_DEFAULTS)
    if unknown:
        raise AssetError(f"unknown cup decomposition settings: {', '.join(sorted(unknown))}")
    out = {**CUP_DEFAULTS, **opts}
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in out.items() if v is not None}


def _toml_value(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:.6g}" if "e" not in f"{v:.6g}" and "." in f"{v:.6g}" else repr(v)
    return repr(v) if not isinstance(v, str) else f'"{v}"'


def _volume(points: np.ndarray) -> float:
    from scipy.spatial import ConvexHull, QhullError

    try:
        return float(ConvexHull(points).volume)
    except QhullError:
        return 0.0


def merge_sequence(pieces: list[np.ndarray]) -> list[list[np.ndarray]]:
    """Greedy merging of convex pieces: at each step the two pieces whose joint hull adds the least
    volume (hull volume minus the two pieces' volumes) become one (their hull's vertices).
    Returns the decompositions with ``len(pieces)``, ``len(pieces) - 1``, ..., 1 pieces
    (index ``k`` holds ``len(pieces) - k`` pieces). Deterministic: ties go to the lowest indices."""
    cur = [hull(p)[0] for p in pieces]
    vol = [_volume(p) for p in cur]
    cost: dict[tuple[int, int], float] = {}
    ids = list(range(len(cur)))
    store = dict(zip(ids, cur))
    vols = dict(zip(ids, vol))

    def pair_cost(i: int, j: int) -> float:
        both = np.vstack([store[i], store[j]])
        return _volume(both) - vols[i] - vols[j]

    for a in range(len(ids)):
        for b in range(a + 1, len(ids)):
            cost[(ids[a], ids[b])] = pair_cost(ids[a], ids[b])
    out = [[store[i] for i in sorted(store)]]
    nxt = len(ids)
    while len(store) > 1:
        (i, j), _ = min(cost.items(), key=lambda kv: (kv[1], kv[0]))
        merged = hull(np.vstack([store[i], store[j]]))[0]
        for k in (i, j):
            del store[k], vols[k]
        cost = {p: c for p, c in cost.items() if i not in p and j not in p}
        store[nxt], vols[nxt] = merged, _volume(merged)
        for k in store:
            if k != nxt:
                cost[(k, nxt)] = pair_cost(k, nxt)
        nxt += 1
        out.append([store[k] for k in sorted(store)])
    return out


def record_collision(folder, decomposer: str, note: str = "", samples: int = DEFAULT_SAMPLES,
                     seed: int = DEFAULT_SEED) -> CollisionError:
    """Measure the existing ``collision.obj`` of the object pack ``folder`` against its visual mesh
    and write ``collision.toml`` (``decomposer`` and ``note`` say how the pieces were made)."""
    from pathlib import Path

    from e2r.assets.meshes import read_mesh, read_pieces

    folder = Path(folder)
    _, _, _, vmesh = _urdf_parts(folder / "model.urdf")
    scale = np.array([float(x) for x in vmesh.get("scale", "1 1 1").split()])
    verts, faces = read_mesh(folder / vmesh.get("filename"))
    pieces = read_pieces(folder / "collision.obj")
    err = collision_error((verts * scale, faces), [p * scale for p in pieces], samples=samples, seed=seed)
    (folder / RECORD_FILE).write_text(
        "# How collision.obj was made and its error against the visual mesh:\n"
        "# a sampled two-sided surface distance, millimetres (see e2r/assets/decompose.py).\n"
        f'decomposer = "{decomposer}"\n' + (f'note = "{note}"\n' if note else "")
        + f'visual = "{vmesh.get("filename")}"\npieces = {len(pieces)}\n\n[error]\n'
        + err.toml_body())
    return err


# ----------------------------------------------------------------------------------------------
# cup: a deterministic decomposition for a cup-like object (a thin-walled body about a vertical
# axis, open at the top, with an optional handle), derived from the visual mesh
def clip_points(verts: np.ndarray, faces: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """The points (k, 3) whose convex hull is the hull of the part of the surface ``(verts, faces)``
    inside the convex cell ``planes`` (p, 4), ``n . x + d <= 0`` inside: every triangle clipped to the
    cell (Sutherland-Hodgman), its remaining corners. (0, 3) when nothing is inside."""
    s = verts @ planes[:, :3].T + planes[:, 3]  # (v, p)
    st = s[faces]  # (f, 3, p)
    inside_all = (st <= 0).all(axis=(1, 2))
    outside_one = (st > 0).all(axis=1).any(axis=1)
    pts = [verts[np.unique(faces[inside_all])]]
    for t in np.flatnonzero(~inside_all & ~outside_one):
        poly = [verts[i] for i in faces[t]]
        for n_d in planes:
            if not poly:
                break
            out = []
            for k in range(len(poly)):
                a, b = poly[k], poly[(k + 1) % len(poly)]
                sa, sb = a @ n_d[:3] + n_d[3], b @ n_d[:3] + n_d[3]
                if sa <= 0:
                    out.append(a)
                if (sa <= 0) != (sb <= 0):
                    out.append(a + (sa / (sa - sb)) * (b - a))
            poly = out
        if poly:
            pts.append(np.array(poly))
    return np.vstack(pts) if pts else np.zeros((0, 3))


@dataclass(frozen=True)
class CupFrame:
    """What :func:`cup_decomposition` derived from the mesh (metres, the mesh's frame)."""

    centre: tuple[float, float]
    """The cup's vertical axis (x, y): a circle fit of the outer wall."""
    radius: float
    """Outer wall radius (median of the wall's outer points)."""
    handle: tuple[float, float, float] | None
    """(azimuth rad, hole centre's distance from the axis, hole centre's height); None: no handle."""
    handle_cut: float
    """The plane between cup and handle: distance from the axis along the handle's azimuth."""


def cup_frame(verts: np.ndarray, wall: tuple[float, float] = (0.4, 0.8), handle_margin: float = 0.001) -> CupFrame:
    """The cup's axis, outer radius and handle, from the vertices of the mesh: the axis and radius
    by a circle fit (twice, dropping outliers such as the handle) of the vertices between the
    ``wall`` fractions of the height; the handle as the vertices more than 25 % of the radius
    outside the wall, its azimuth their circular mean, its hole centre the middle of the bounding
    box of the mesh beyond the cut (within half a radius of the handle's plane); the cut
    between cup and handle ``handle_margin`` outside the wall."""
    z0, z1 = verts[:, 2].min(), verts[:, 2].max()
    band = verts[(verts[:, 2] > z0 + wall[0] * (z1 - z0)) & (verts[:, 2] < z0 + wall[1] * (z1 - z0))]
    if len(band) < 8:  # a coarse mesh with no vertex at mid height: every vertex
        band = verts
    keep = np.ones(len(band), bool)
    for _ in range(3):
        p = band[keep]
        A = np.c_[2 * p[:, 0], 2 * p[:, 1], np.ones(len(p))]
        cx, cy, c = np.linalg.lstsq(A, (p[:, :2] ** 2).sum(1), rcond=None)[0]
        r_fit = np.sqrt(c + cx * cx + cy * cy)
        r = np.hypot(band[:, 0] - cx, band[:, 1] - cy)
        keep = np.abs(r - r_fit) < 0.1 * r_fit
    r = np.hypot(band[:, 0] - cx, band[:, 1] - cy)
    outer = r[keep & (r >= r_fit)]
    radius = float(np.quantile(outer, 0.95)) if len(outer) else float(r_fit)
    rv = np.hypot(verts[:, 0] - cx, verts[:, 1] - cy)
    far = verts[rv > 1.25 * radius]
    handle = None
    if len(far) >= 8:
        az = np.arctan2(far[:, 1] - cy, far[:, 0] - cx)
        phi = float(np.arctan2(np.sin(az).mean(), np.cos(az).mean()))
        u = np.array([np.cos(phi), np.sin(phi)])
        hand = verts[((verts[:, :2] - [cx, cy]) @ u > radius + handle_margin)
                     & (np.abs((verts[:, :2] - [cx, cy]) @ [-u[1], u[0]]) < 0.5 * radius)]
        du = (hand[:, :2] - [cx, cy]) @ u
        handle = (phi, float(du.min() + du.max()) / 2, float(hand[:, 2].min() + hand[:, 2].max()) / 2)
    return CupFrame(centre=(float(cx), float(cy)), radius=radius, handle=handle, handle_cut=radius + handle_margin)


def cup_decomposition(verts: np.ndarray, faces: np.ndarray, sectors: int | tuple[int, ...] = 8, z_cuts: tuple[float, ...] = (),
                      handle_segments: int = 8, top_band: float | None = None, phase: float = 0.5,
                      handle_margin: float = 0.001, overlap: float = 0.0005,
                      handle_tolerance: float = 0.0035) -> tuple[list[np.ndarray], CupFrame]:
    """Convex pieces (each (k, 3), the mesh's units) of a cup-like mesh, deterministic (no search):

    * the cup's body is cut into horizontal bands at the heights ``z_cuts`` (mesh units) and each
      band into ``sectors`` equal angular sectors about the cup's axis (:func:`cup_frame`; one
      count for every band or one per band, 1: the band is one piece), the
      sector boundaries at ``phase`` sector widths from the handle's azimuth (so that, at 0.5, the
      handle's middle is in the middle of a sector); below the height ``top_band`` (None: the top
      cut) the body is cut from the handle by the plane ``handle_cut`` outside the wall;
    * the handle (beyond that plane, below ``top_band``) is cut into wedges about the axis through
      its hole centre, perpendicular to the handle's plane: 4 equal ones (the first centred on the
      handle's outer bar), then the wedge whose piece strays farthest from the mesh (its cut faces
      left out, 2,000 sampled points) is halved, until every piece is within ``handle_tolerance``
      (mesh units) or there are ``handle_segments`` wedges (1: the handle is one piece);
    * each piece is the convex hull of the mesh inside its cell (:func:`clip_points`), the cell
      widened by ``overlap`` (mesh units) across each of its cut planes (a wedge's sides turned out
      by the angle that moves them by ``overlap`` at the wall, or at the handle's hole, so that its
      apex stays on its axis), so that neighbouring pieces
      overlap and a cut face lies inside the neighbour (it is no surface of the union; the error
      metric, :func:`collision_error`, counts a face only where it is not strictly inside another piece).

    A sector of angle ``t`` of a wall of inner radius ``r`` adds at most ``r (1 - cos(t / 2))`` of
    material on its inner side (its chord); a band keeps the hull from bridging a change of the
    wall's profile (a thick foot, a flaring rim). Cells with no volume are dropped."""
    if isinstance(handle_segments, bool) or not isinstance(handle_segments, int) or handle_segments < 1:
        raise AssetError(f"--handle-segments must be an integer >= 1, got {handle_segments!r}")
    verts = np.asarray(verts, np.float64)
    frame = cup_frame(verts, handle_margin=handle_margin)
    cx, cy = frame.centre
    z0, z1 = float(verts[:, 2].min()), float(verts[:, 2].max())
    cuts = sorted(float(z) for z in z_cuts)
    if any(not z0 < z < z1 for z in cuts):
        raise AssetError(f"--z-cuts must lie inside the mesh's height ({z0:.4g} .. {z1:.4g}), got {list(z_cuts)}")
    bounds = [z0 - 1.0] + cuts + [z1 + 1.0]
    per_band = (sectors,) * (len(bounds) - 1) if isinstance(sectors, int) and not isinstance(sectors, bool) else tuple(sectors)
    if len(per_band) != len(bounds) - 1 or any(isinstance(n, bool) or not isinstance(n, int) or n == 2 or n < 1
                                                 for n in per_band):
        raise AssetError(f"--sectors must be one integer or one per band ({len(bounds) - 1} band{'s' if len(bounds) > 2 else ''}), each 1 (the whole "
                         f"band) or >= 3, got {sectors!r}")
    top = cuts[-1] if top_band is None and cuts else (z1 + 1.0 if top_band is None else float(top_band))
    phi = frame.handle[0] if frame.handle else 0.0
    u = np.array([np.cos(phi), np.sin(phi), 0.0])
    w = np.array([-u[1], u[0], 0.0])
    c3 = np.array([cx, cy, 0.0])
    cut_plane = np.r_[u, -(u @ c3) - frame.handle_cut]  # inside: the cup side

    def half_plane_through_axis(angle: float, side: float) -> np.ndarray:
        """The vertical plane through the axis at azimuth ``angle``; ``side`` +1 keeps the
        counter-clockwise side."""
        n = side * np.array([np.sin(angle), -np.cos(angle), 0.0])
        return np.r_[n, -(n @ c3)]

    pieces: list[np.ndarray] = []

    def add(flat: list[np.ndarray], wedges: list[np.ndarray] = ()) -> None:
        """The piece of the cell: the ``flat`` planes moved out by ``overlap``, the ``wedges``
        (planes through an axis, already turned out by an angle) as given."""
        pl = np.array(flat)
        pl[:, 3] -= overlap  # n . x + d <= overlap: the cell widened
        pts = clip_points(verts, faces, np.vstack([pl] + [np.array(wedges).reshape(-1, 4)]))
        if len(pts) >= 4 and _volume(pts) > 1e-12:
            pieces.append(hull(pts)[0])

    turn = overlap / frame.radius  # a sector widened by ``overlap`` at the wall
    for lo, hi, n_sec in zip(bounds[:-1], bounds[1:], per_band):
        slab = [np.array([0, 0, -1.0, lo]), np.array([0, 0, 1.0, -hi])]
        width = 2 * np.pi / n_sec
        for j in range(n_sec):
            a = phi + (j - phase) * width
            sides = [half_plane_through_axis(a - turn, 1.0), half_plane_through_axis(a + width + turn, -1.0)] if n_sec > 1 else []
            add(slab + ([cut_plane] if frame.handle and hi <= top + 1e-12 else []), sides)
    if frame.handle:
        _, hu, hz = frame.handle
        hc = c3 + hu * u + np.array([0, 0, hz])
        ez = np.array([0, 0, 1.0])
        rest = [np.r_[-u, (u @ c3) + frame.handle_cut], np.array([0, 0, 1.0, -top])]

        turn_h = overlap / max(hu - frame.handle_cut, overlap)

        def wedge_planes(a0: float, a1: float) -> np.ndarray:
            """The two planes (2, 4) of the wedge between the directions cos(a) u + sin(a) z
            (a0 < a < a1) from the hole centre."""
            n0 = np.sin(a0) * u - np.cos(a0) * ez  # n . (x - hc) <= 0 on the a > a0 side
            n1 = np.cos(a1) * ez - np.sin(a1) * u
            return np.array([np.r_[n0, -(n0 @ hc)], np.r_[n1, -(n1 @ hc)]])

        def wedge(a0: float, a1: float) -> tuple[np.ndarray | None, tuple[float, float]]:
            """The handle's piece between the directions a0 and a1, and the angles."""
            pl = np.vstack([np.array(rest) - [0, 0, 0, overlap], wedge_planes(a0 - turn_h, a1 + turn_h)])
            pts = clip_points(verts, faces, pl)
            return (hull(pts)[0] if len(pts) >= 4 and _volume(pts) > 1e-12 else None), (a0, a1)

        def wedge_error(piece: np.ndarray | None, angles: tuple[float, float]) -> float:
            """Largest distance to the mesh of the piece's surface, its cut faces left out."""
            if piece is None:
                return 0.0
            hv, hf, _ = hull(piece)
            pts = sample_surface(hv, hf, 2000, np.random.default_rng(0))
            pl = np.vstack([np.array(rest), wedge_planes(*angles)])
            keep = np.all(pts @ pl[:, :3].T + pl[:, 3] < -1e-4, axis=1)  # strictly inside the cell: not a cut face
            return float(surface_distance(pts[keep], verts, faces).max()) if keep.any() else 0.0

        if handle_segments == 1:
            pts = clip_points(verts, faces, np.array(rest) - np.array([0, 0, 0, overlap]))
            if len(pts) >= 4 and _volume(pts) > 1e-12:
                pieces.append(hull(pts)[0])
        else:
            k0 = min(4, handle_segments)
            edges = [(j - 0.5) * 2 * np.pi / k0 for j in range(k0 + 1)]  # wedge 0 centred on the outer bar
            parts = [wedge(a, b) for a, b in zip(edges[:-1], edges[1:])]
            errs = [wedge_error(*pc) for pc in parts]
            while len(edges) - 1 < handle_segments and max(errs) > handle_tolerance:
                j = int(np.argmax(errs))  # the worst wedge is halved (ties: the first)
                mid = (edges[j] + edges[j + 1]) / 2
                edges.insert(j + 1, mid)
                halves = [wedge(edges[j], mid), wedge(mid, edges[j + 2])]
                parts[j:j + 1] = halves
                errs[j:j + 1] = [wedge_error(*pc) for pc in halves]
            pieces += [pc for pc, _ in parts if pc is not None]
    if not pieces:
        raise AssetError("the cup decomposition produced no convex piece; is the mesh a cup with a vertical axis?")
    return pieces, frame
