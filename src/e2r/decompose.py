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
    (:func:`e2r.metrics.sample_mesh_surface`, raising AssetError instead of MetricsError)."""
    from e2r.metrics import MetricsError, sample_mesh_surface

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
    """The installed CoACD version; AssetError (naming the extra) when it is not installed."""
    try:
        from importlib.metadata import version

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

    from e2r.mesh_import import _quiet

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


def decompose_pack(folder, max_pieces: int, threshold: float = 0.05, seed: int = DEFAULT_SEED,
                   samples: int = DEFAULT_SAMPLES, preprocess_resolution: int = 50) -> DecomposeReport:
    """Re-derive the collision geometry of the object pack in ``folder`` (``object.toml`` +
    ``model.urdf``) from its visual mesh with CoACD (:func:`convex_decomposition`): writes
    ``collision.obj`` (one ``o`` group per piece), points the URDF's ``<collision>`` at it with the
    visual's origin and scale, recomputes the inertial (uniform density over the pieces, the URDF's
    mass kept) and writes the record ``collision.toml`` (settings, piece count, error in mm)."""
    import xml.etree.ElementTree as ET
    from pathlib import Path

    from scipy.spatial.transform import Rotation

    from e2r.assets import OBJECT_FILE, read_toml
    from e2r.mesh_import import principal_axes, read_mesh, solid_properties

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
    pieces = convex_decomposition(verts, faces, max_pieces, threshold=threshold, seed=seed,
                                  preprocess_resolution=preprocess_resolution)
    err = collision_error((verts * scale, faces), [p * scale for p in pieces], samples=samples, seed=seed)
    version = coacd_version()
    write_pieces(folder / "collision.obj", pieces,
                 f"{folder.name}: CoACD {version} of {vpath.name} (max_convex_hull {max_pieces}, threshold {threshold:g}, "
                 f"seed {seed}), {len(pieces)} convex pieces (one 'o' group each); error vs the visual mesh: "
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
    moments, axes = principal_axes(props.inertia)
    inertial.clear()
    inertial.append(ET.Comment(f" uniform density over the {len(pieces)} collision pieces (e2r assets decompose); "
                               "inertial frame = principal axes at the centre of mass "))
    ET.SubElement(inertial, "origin", xyz=" ".join(f"{v:.9g}" for v in props.com),
                  rpy=" ".join(f"{v:.9g}" for v in Rotation.from_matrix(axes).as_euler("xyz")))
    ET.SubElement(inertial, "mass", value=f"{mass:.9g}")
    ET.SubElement(inertial, "inertia", ixx=f"{moments[0]:.9g}", ixy="0", ixz="0", iyy=f"{moments[1]:.9g}", iyz="0",
                  izz=f"{moments[2]:.9g}")
    ET.indent(tree, "  ")
    tree.write(urdf, encoding="unicode", xml_declaration=True)
    (folder / RECORD_FILE).write_text(
        "# How collision.obj was made (e2r assets decompose) and its error against the visual mesh:\n"
        "# a sampled two-sided surface distance, millimetres (see e2r/decompose.py).\n"
        f'decomposer = "coacd"\nversion = "{version}"\nvisual = "{vmesh.get("filename")}"\n'
        f"max_pieces = {max_pieces}\nthreshold = {threshold!r}\nseed = {seed}\npreprocess_resolution = {preprocess_resolution}\n"
        f"pieces = {len(pieces)}\nvolume_cm3 = {props.volume * 1e6:.3f}\n\n[error]\n"
        + err.toml_body())
    # the spec's description names the piece count
    import re

    text = (folder / OBJECT_FILE).read_text()
    text = re.sub(r"\d+ convex pieces?( \(a box\))?", f"{len(pieces)} convex piece{'s' if len(pieces) != 1 else ''}", text, count=1)
    (folder / OBJECT_FILE).write_text(text)
    return DecomposeReport(folder=folder, pieces=len(pieces), error=err, mass=mass, volume=props.volume)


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

    from e2r.mesh_import import read_mesh, read_pieces

    folder = Path(folder)
    _, _, _, vmesh = _urdf_parts(folder / "model.urdf")
    scale = np.array([float(x) for x in vmesh.get("scale", "1 1 1").split()])
    verts, faces = read_mesh(folder / vmesh.get("filename"))
    pieces = read_pieces(folder / "collision.obj")
    err = collision_error((verts * scale, faces), [p * scale for p in pieces], samples=samples, seed=seed)
    (folder / RECORD_FILE).write_text(
        "# How collision.obj was made and its error against the visual mesh:\n"
        "# a sampled two-sided surface distance, millimetres (see e2r/decompose.py).\n"
        f'decomposer = "{decomposer}"\n' + (f'note = "{note}"\n' if note else "")
        + f'visual = "{vmesh.get("filename")}"\npieces = {len(pieces)}\n\n[error]\n'
        + err.toml_body())
    return err
