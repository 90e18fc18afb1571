"""Approach coverage (AC, cells of the operational space) and grasp coverage (GC, voxels of the
object frame), their curves against rollouts and the per-generation tracker. Units: metres."""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from e2r.assets.meshes import sample_mesh_surface, triangle_areas
from e2r.errors import MetricsError

log = logging.getLogger(__name__)

AC_CELL = 0.04
"""Default AC cell edge (m). The paper says "a volume of 4 cm^3" per cell; read as 4 cm edges."""
AC_CELL_4CM3 = 4e-6 ** (1.0 / 3.0)
"""The other reading of the paper's cell: a cube of 4 cm^3 volume, 1.587 cm edges."""
GC_VOXEL = 0.01
"""Default GC voxel edge (m): the paper's 1 cm^3 voxels (1 cm edges)."""

_EPS = 1e-9
"""Tolerance, in cell units, for points on a cell boundary (they go to the upper cell)."""
_CHUNK_POINTS = 1 << 21
"""Points processed at once (bounds memory for repertoires of ~1e5 paths)."""


# ----------------------------------------------------------------------------------------------
# paths


def as_flat_paths(paths: Any, offsets: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Paths in any accepted form -> ``(flat (m, 3), offsets (n + 1,) int64)`` (no copy when possible).

    ``paths``: a list of ``(len_i, 3)`` arrays; a flat ``(m, 3)`` array with ``offsets``; a
    Repertoire / mapping with ``ee_path`` and ``ee_path_offsets``; an ``(n, T, 3)`` NaN-padded array
    (``Outcomes.ee_path``); a single ``(len, 3)`` array is one path.
    """
    if offsets is None:
        src = None
        if isinstance(paths, Mapping) and "ee_path" in paths:
            src = (paths["ee_path"], paths["ee_path_offsets"])
        elif not isinstance(paths, (list, tuple, np.ndarray)) and hasattr(paths, "ee_path"):
            src = (paths.ee_path, paths.ee_path_offsets)
        if src is not None:
            paths, offsets = src
    if offsets is not None:
        flat = np.asarray(paths)
        off = np.asarray(offsets, dtype=np.int64)
        if flat.ndim != 2 or flat.shape[1] != 3:
            raise MetricsError(f"flat paths must have shape (m, 3), got {flat.shape}")
        if off.ndim != 1 or len(off) < 1 or off[0] != 0 or off[-1] != len(flat) or np.any(np.diff(off) < 0):
            raise MetricsError("offsets must be non-decreasing, start at 0 and end at len(flat)")
        return flat, off
    if isinstance(paths, np.ndarray) and paths.ndim == 2:  # a single path
        return paths.reshape(-1, 3), np.array([0, len(paths)], dtype=np.int64)
    if isinstance(paths, np.ndarray) and paths.ndim == 3:  # (n, T, 3), e.g. Outcomes.ee_path
        n, t = paths.shape[:2]
        return paths.reshape(n * t, 3), np.arange(n + 1, dtype=np.int64) * t
    arrs = [np.asarray(p).reshape(-1, 3) for p in paths]
    off = np.zeros(len(arrs) + 1, dtype=np.int64)
    if arrs:
        off[1:] = np.cumsum([len(a) for a in arrs])
        flat = np.concatenate(arrs)
    else:
        flat = np.zeros((0, 3))
    return flat, off


def split_paths(paths: Any, offsets: np.ndarray | None = None) -> list[np.ndarray]:
    """Paths in any accepted form -> list of ``(len_i, 3)`` arrays (views of the flat array)."""
    flat, off = as_flat_paths(paths, offsets)
    return [flat[off[i] : off[i + 1]] for i in range(len(off) - 1)]


def _densify(pts: np.ndarray, pid: np.ndarray, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Insert points on each segment (within one path) so that consecutive points are <= ``step`` apart."""
    m = len(pts)
    if m < 2:
        return pts, pid
    d = np.zeros_like(pts)
    d[:-1] = pts[1:] - pts[:-1]
    same = np.zeros(m, bool)
    same[:-1] = pid[1:] == pid[:-1]
    length = np.linalg.norm(d, axis=1)
    ok = same & np.isfinite(length)
    s = np.ones(m, np.int64)
    s[ok] = np.maximum(1, np.ceil(length[ok] / step - _EPS)).astype(np.int64)
    d[~ok] = 0.0
    rep = np.repeat(np.arange(m), s)
    start = np.cumsum(s) - s
    t = (np.arange(len(rep)) - start[rep]) / s[rep]
    return pts[rep] + t[:, None] * d[rep], pid[rep]


def _check_box(box_lo, box_hi, cell: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lo = np.asarray(box_lo, dtype=np.float64).reshape(-1)
    hi = np.asarray(box_hi, dtype=np.float64).reshape(-1)
    if lo.shape != (3,) or hi.shape != (3,):
        raise MetricsError(f"box_lo and box_hi must be 3-vectors, got shapes {lo.shape} and {hi.shape}")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
        raise MetricsError(f"the operational-space box needs box_hi > box_lo on every axis, got {lo} and {hi}")
    if not (cell > 0 and math.isfinite(cell)):
        raise MetricsError(f"the AC cell edge must be a positive number of metres, got {cell}")
    shape = np.maximum(1, np.ceil((hi - lo) / cell - _EPS)).astype(np.int64)
    return lo, hi, shape


def grid_shape(box_lo, box_hi, cell: float = AC_CELL) -> tuple[int, int, int]:
    """Number of AC cells along x, y, z: ``ceil((hi - lo) / cell)`` (the last cell of an axis is
    truncated by the box when the extent is not a multiple of ``cell``)."""
    return tuple(int(v) for v in _check_box(box_lo, box_hi, cell)[2])


def n_cells(box_lo, box_hi, cell: float = AC_CELL) -> int:
    """Total number of AC cells of the box (the denominator of AC)."""
    return int(np.prod(grid_shape(box_lo, box_hi, cell)))


def cell_ids(points: np.ndarray, box_lo, box_hi, cell: float = AC_CELL) -> np.ndarray:
    """Cell id of each point, ``(m,)`` int64, -1 for points outside the closed box or non-finite.

    Cell ``(i, j, k) = floor((p - box_lo) / cell)`` (a point on an inner cell boundary belongs to the
    upper cell; a point on the upper box face belongs to the last cell); id ``= i + nx * (j + ny * k)``.
    """
    lo, hi, shape = _check_box(box_lo, box_hi, cell)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    with np.errstate(invalid="ignore"):
        inside = np.all((p >= lo) & (p <= hi), axis=1)
    q = np.floor((p[inside] - lo) / cell + _EPS).astype(np.int64)
    q = np.minimum(np.maximum(q, 0), shape - 1)
    out = np.full(len(p), -1, np.int64)
    out[inside] = q[:, 0] + shape[0] * (q[:, 1] + shape[1] * q[:, 2])
    return out


def cell_centers(ids: np.ndarray, box_lo, box_hi, cell: float = AC_CELL) -> np.ndarray:
    """World-frame centres (m) of the full-size cells ``ids`` ``(k,)`` -> ``(k, 3)``."""
    lo, _, shape = _check_box(box_lo, box_hi, cell)
    ids = np.asarray(ids, dtype=np.int64)
    i = ids % shape[0]
    j = (ids // shape[0]) % shape[1]
    k = ids // (shape[0] * shape[1])
    return lo + (np.stack([i, j, k], axis=1) + 0.5) * cell


def _path_chunks(off: np.ndarray, max_points: int | None = None):
    """Yield ``(first_path, end_path)`` ranges holding about ``max_points`` points each."""
    max_points = _CHUNK_POINTS if max_points is None else max_points
    n = len(off) - 1
    a = 0
    while a < n:
        b = int(np.searchsorted(off, off[a] + max_points, side="right")) - 1
        b = min(max(b, a + 1), n)
        yield a, b
        a = b


def _first_visits(flat: np.ndarray, off: np.ndarray, key: np.ndarray, box_lo, box_hi, cell: float,
                  densify: bool) -> tuple[np.ndarray, np.ndarray]:
    """Visited cell ids (sorted, unique) and, for each, the minimum ``key`` of the paths visiting it."""
    _check_box(box_lo, box_hi, cell)
    all_ids, all_keys = [], []
    for a, b in _path_chunks(off):
        pts = np.asarray(flat[off[a] : off[b]], dtype=np.float64)
        pid = np.repeat(np.arange(a, b), np.diff(off[a : b + 1]))
        if densify:
            pts, pid = _densify(pts, pid, cell / 2.0)
        ids = cell_ids(pts, box_lo, box_hi, cell)
        keep = ids >= 0
        ids, k = ids[keep], key[pid[keep]]
        ids, k = _min_per_id(ids, k)
        all_ids.append(ids)
        all_keys.append(k)
    if not all_ids:
        return np.zeros(0, np.int64), np.zeros(0, key.dtype)
    return _min_per_id(np.concatenate(all_ids), np.concatenate(all_keys))


def _min_per_id(ids: np.ndarray, key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unique ``ids`` (sorted) and the minimum ``key`` for each."""
    if len(ids) == 0:
        return ids, key
    order = np.lexsort((key, ids))
    ids, key = ids[order], key[order]
    first = np.ones(len(ids), bool)
    first[1:] = ids[1:] != ids[:-1]
    return ids[first], key[first]


def with_extra_points(flat: np.ndarray, off: np.ndarray, extra_points: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Paths ``(flat, off)`` of n successes followed by ``extra_points`` (n, 3) or (n, j, 3) as
    n * j one-point paths (success i's j points are paths ``n + i * j ...``; NaN rows count
    nothing): e.g. the recorded pose at T/2, b4, which lies past the path's end (first touch)
    whenever the touch came before T/2. Unchanged when ``extra_points`` is None."""
    if extra_points is None:
        return flat, off
    n = len(off) - 1
    e = np.asarray(extra_points, np.float64)
    if e.ndim not in (2, 3) or e.shape[0] != n or e.shape[-1] != 3:
        raise MetricsError(f"extra_points must have shape ({n}, 3) or ({n}, j, 3), one row per path, "
                           f"got {np.shape(extra_points)}")
    pts = e.reshape(-1, 3)
    flat2 = np.concatenate([np.asarray(flat, np.float64).reshape(-1, 3), pts])
    off2 = np.concatenate([off, off[-1] + np.arange(1, len(pts) + 1, dtype=np.int64)])
    return flat2, off2


def _extra_keys(key: np.ndarray, extra_points: np.ndarray | None) -> np.ndarray:
    """``key`` (n,) of the paths, repeated for their extra points (see :func:`with_extra_points`)."""
    if extra_points is None:
        return key
    e = np.asarray(extra_points)
    j = 1 if e.ndim == 2 else (e.shape[1] if e.ndim == 3 else 0)
    return np.concatenate([key, np.repeat(key, j)])


def visited_cells(paths: Any, box_lo, box_hi, cell: float = AC_CELL, *, offsets: np.ndarray | None = None,
                  densify: bool = False, extra_points: np.ndarray | None = None) -> np.ndarray:
    """Sorted unique ids (int64, see :func:`cell_ids`) of the AC cells visited by ``paths``.

    Only the sampled points count (one per control step) unless ``densify``: then every segment of
    a path is linearly interpolated to steps <= ``cell / 2`` first (a segment that only clips a cell
    corner over less than that can still be missed). Points outside the box are ignored.
    Union over several calls (``np.union1d``) gives incremental coverage. ``extra_points`` (n, 3)
    or (n, j, 3): points of each success counted besides its path (:func:`with_extra_points`).
    """
    flat, off = as_flat_paths(paths, offsets)
    key = _extra_keys(np.zeros(len(off) - 1, np.int64), extra_points)
    flat, off = with_extra_points(flat, off, extra_points)
    return _first_visits(flat, off, key, box_lo, box_hi, cell, densify)[0]


def approach_coverage(paths: Any, box_lo, box_hi, cell: float = AC_CELL, *, offsets: np.ndarray | None = None,
                      densify: bool = False, extra_points: np.ndarray | None = None) -> float:
    """Approach coverage AC in [0, 1]: visited cells / cells of the box.

    ``paths``: the successful end-effector paths up to first touch (world frame, m), as a list of
    ``(len_i, 3)`` arrays, a flat ``(m, 3)`` array with ``offsets`` ``(n + 1,)``, or a Repertoire.
    ``box_lo``, ``box_hi`` ``(3,)``: the operational-space box (m), closed. ``cell``: cell edge (m);
    the paper's "volume of 4 cm^3" is read as 4 cm edges (default 0.04). Cells are anchored at
    ``box_lo``; the last cell of an axis is truncated when the extent is not a multiple of ``cell``.
    Points outside the box (and NaN) are ignored. See :func:`visited_cells` for ``densify`` and
    ``extra_points``. Readings (docs/fidelity.md): ``cell=AC_CELL_4CM3`` takes "a volume of
    4 cm^3" literally (a 1.59 cm cube); ``extra_points=b4`` counts the recorded T/2 pose too
    (the repertoire stores the path up to first touch only, not the whole trajectory).
    """
    ids = visited_cells(paths, box_lo, box_hi, cell, offsets=offsets, densify=densify, extra_points=extra_points)
    return len(ids) / n_cells(box_lo, box_hi, cell)


# ----------------------------------------------------------------------------------------------
# grasp coverage


def _voxel_index(points: np.ndarray, voxel: float) -> np.ndarray:
    if not (voxel > 0 and math.isfinite(voxel)):
        raise MetricsError(f"the GC voxel edge must be a positive number of metres, got {voxel}")
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    return np.floor(p / voxel + _EPS).astype(np.int64)


def contact_voxels(contact_points: np.ndarray, voxel: float = GC_VOXEL) -> np.ndarray:
    """Unique voxel indices ``(k, 3)`` int64 (lexicographically sorted) holding at least one point.

    Grid anchored at the object-frame origin: voxel ``floor(p / voxel)`` (a point on a voxel
    boundary goes to the upper voxel). Non-finite rows (no contact) are ignored.
    """
    return np.unique(_voxel_index(contact_points, voxel), axis=0).reshape(-1, 3)


def surface_voxels(points: np.ndarray, voxel: float = GC_VOXEL) -> np.ndarray:
    """Voxels ``(k, 3)`` int64 crossed by a surface, from dense samples ``points`` ``(m, 3)`` of it
    (object frame, m), with the grid of :func:`contact_voxels`. The samples must be dense enough to
    hit every crossed voxel (see :func:`mesh_surface_voxels`)."""
    return contact_voxels(points, voxel)


def _rows_in(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mask of the rows of ``a`` (k, 3) that are rows of ``b`` (j, 3), int64."""
    if len(a) == 0 or len(b) == 0:
        return np.zeros(len(a), bool)
    both = np.concatenate([a, b])
    lo = both.min(axis=0)
    span = both.max(axis=0) - lo + 1
    pack = lambda v: (v[:, 0] - lo[0]) + span[0] * ((v[:, 1] - lo[1]) + span[1] * (v[:, 2] - lo[2]))  # noqa: E731
    return np.isin(pack(a), pack(b))


def snap_to_surface(points: np.ndarray, surface_points: np.ndarray) -> np.ndarray:
    """Each finite point ``(n, 3)`` replaced by its nearest surface sample (``(m, 3)``, cKDTree);
    non-finite rows are dropped. Contacts lie on the collision geometry (convex pieces plus a
    ~1 mm margin), a few mm off the visual surface, so the GC *fraction* counts the surface voxel
    of the nearest surface point, not the raw voxel of the contact."""
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    sp = np.asarray(surface_points, dtype=np.float64).reshape(-1, 3)
    sp = sp[np.all(np.isfinite(sp), axis=1)]
    if not len(p) or not len(sp):
        return np.zeros((0, 3))
    return sp[cKDTree(sp).query(p)[1]]


def grasp_coverage(contact_points: np.ndarray, voxel: float = GC_VOXEL, surface_points: np.ndarray | None = None) -> dict:
    """Grasp coverage GC of first-contact points ``(n, 3)`` (object frame, m; NaN rows ignored).

    Returns ``count``: number of voxels (edge ``voxel``, grid anchored at the origin, index
    ``floor(p / voxel)``) holding at least one contact (the paper's GC); ``fraction``: with
    ``surface_points`` (dense samples of the object surface, ``(m, 3)``, object frame) the share of
    the surface voxels that hold a contact (contacts in voxels the samples missed are not counted,
    so ``fraction <= 1``), else None; ``n_surface``: number of surface voxels (or None);
    ``off_surface``: contact voxels outside the sampled surface voxels (or None), a sanity check;
    ``on_surface``: ``count - off_surface``, the paper's GC counting only voxels the surface crosses
    (contacts sit on the collision geometry, a few mm off the visual surface; or None).
    """
    cv = contact_voxels(contact_points, voxel)
    out: dict = {"count": int(len(cv)), "fraction": None, "n_surface": None, "off_surface": None,
                 "on_surface": None}
    if surface_points is not None:
        sv = surface_voxels(surface_points, voxel)
        if len(sv) == 0:
            raise MetricsError("surface_points hold no finite point")
        on = _rows_in(cv, sv)
        snapped = contact_voxels(snap_to_surface(contact_points, surface_points), voxel)
        out.update(fraction=float(_rows_in(snapped, sv).sum()) / len(sv), n_surface=int(len(sv)),
                   off_surface=int((~on).sum()), on_surface=int(on.sum()))
    return out


def mesh_surface_voxels(vertices: np.ndarray, faces: np.ndarray, voxel: float = GC_VOXEL,
                        samples_per_voxel: float = 64.0, rng: np.random.Generator | int | None = 0) -> np.ndarray:
    """Voxels ``(k, 3)`` crossed by a mesh surface (object frame, m): :func:`surface_voxels` of
    ``samples_per_voxel * area / voxel**2`` area-uniform samples (voxels crossed by a sliver of
    surface much smaller than ``voxel**2 / samples_per_voxel`` may be missed)."""
    area = float(triangle_areas(vertices, faces).sum())
    n = max(1000, int(math.ceil(samples_per_voxel * area / voxel**2)))
    return surface_voxels(sample_mesh_surface(vertices, faces, n, rng), voxel)


# ----------------------------------------------------------------------------------------------
# curves against rollouts


def coverage_curves(rollout_index: np.ndarray, paths: Any, contact_points: np.ndarray, checkpoints: Iterable[int],
                    box_lo, box_hi, cell: float = AC_CELL, voxel: float = GC_VOXEL, *,
                    offsets: np.ndarray | None = None, densify: bool = False,
                    surface_points: np.ndarray | None = None,
                    extra_points: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Successes, AC and GC of the successes with ``rollout_index < c`` for each checkpoint ``c``.

    ``rollout_index`` ``(n,)``: 0-based rollout of each success; ``paths``: its end-effector path
    (same order, any form accepted by :func:`approach_coverage`); ``contact_points`` ``(n, 3)``: its
    first contact point (object frame). ``checkpoints`` ``(k,)``: numbers of rollouts.

    Returns arrays ``(k,)``: ``rollouts`` (the checkpoints), ``successes`` (int), ``ac`` (float),
    ``gc`` (int voxel count) and, with ``surface_points``, ``gc_fraction`` and ``gc_on_surface``
    (the voxels of ``gc`` that the surface crosses). ``extra_points``: see :func:`visited_cells`
    (e.g. b4, the pose at T/2). Each cell/voxel is
    stamped with the smallest rollout index that reaches it, then counted with ``searchsorted``:
    O(n log n + k log n), equal to recomputing the metrics on each prefix.
    """
    ridx = np.asarray(rollout_index, dtype=np.int64).reshape(-1)
    cps = np.asarray(list(checkpoints) if not isinstance(checkpoints, np.ndarray) else checkpoints, dtype=np.int64)
    cps = cps.reshape(-1)
    flat, off = as_flat_paths(paths, offsets)
    cp = np.asarray(contact_points, dtype=np.float64).reshape(-1, 3)
    n = len(ridx)
    if len(off) - 1 != n or len(cp) != n:
        raise MetricsError(f"rollout_index ({n}), paths ({len(off) - 1}) and contact_points ({len(cp)}) "
                           "must have one row per success")
    successes = np.searchsorted(np.sort(ridx), cps, side="left")
    _, first_cell = _first_visits(*with_extra_points(flat, off, extra_points), _extra_keys(ridx, extra_points),
                                  box_lo, box_hi, cell, densify)
    ac = np.searchsorted(np.sort(first_cell), cps, side="left") / n_cells(box_lo, box_hi, cell)
    finite = np.all(np.isfinite(cp), axis=1)
    vox = _voxel_index(cp[finite], voxel)
    rf = ridx[finite]
    if len(vox):
        uniq, inv = np.unique(vox, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        first_vox = np.full(len(uniq), np.iinfo(np.int64).max, np.int64)
        np.minimum.at(first_vox, inv, rf)
    else:
        uniq, first_vox = np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    out = {"rollouts": cps, "successes": successes.astype(np.int64), "ac": ac.astype(np.float64),
           "gc": np.searchsorted(np.sort(first_vox), cps, side="left").astype(np.int64)}
    if surface_points is not None:
        sv = surface_voxels(surface_points, voxel)
        if len(sv) == 0:
            raise MetricsError("surface_points hold no finite point")
        snapped = np.full_like(cp, np.nan)
        snapped[finite] = snap_to_surface(cp[finite], surface_points)
        svox = _voxel_index(snapped[finite], voxel)
        if len(svox):
            su, sinv = np.unique(svox, axis=0, return_inverse=True)
            first_s = np.full(len(su), np.iinfo(np.int64).max, np.int64)
            np.minimum.at(first_s, sinv.reshape(-1), rf)
            first_s = first_s[_rows_in(su, sv)]
        else:
            first_s = np.zeros(0, np.int64)
        out["gc_fraction"] = np.searchsorted(np.sort(first_s), cps, side="left") / len(sv)
        on = first_vox[_rows_in(uniq, sv)]
        out["gc_on_surface"] = np.searchsorted(np.sort(on), cps, side="left").astype(np.int64)
    return out


def repertoire_curves(repertoire: Any, checkpoints: Iterable[int] | None, box_lo, box_hi, cell: float = AC_CELL,
                      voxel: float = GC_VOXEL, *, densify: bool = False, surface_points: np.ndarray | None = None,
                      budget: int | None = None, n_checkpoints: int = 100,
                      ac_points: str = "path") -> dict[str, np.ndarray]:
    """:func:`coverage_curves` of a loaded repertoire (a Repertoire or a mapping of its arrays).

    ``ac_points``: what AC counts, "path" (default: the end-effector path up to first touch) or
    "path+b4" (also the recorded pose at T/2, which lies past the path when the touch came first).

    ``checkpoints`` None: ``n_checkpoints`` evenly spaced rollout counts from 0 to ``budget``
    (default: the largest rollout index + 1), e.g. use the ``rollouts`` of ``metrics.jsonl``.
    """
    get = (lambda k: repertoire[k]) if isinstance(repertoire, Mapping) else (lambda k: getattr(repertoire, k))
    ridx = np.asarray(get("rollout_index"), dtype=np.int64)
    if checkpoints is None:
        end = budget if budget is not None else (int(ridx.max()) + 1 if len(ridx) else 1)
        checkpoints = np.unique(np.linspace(0, end, n_checkpoints + 1).round().astype(np.int64))
    if ac_points not in ("path", "path+b4"):
        raise MetricsError(f"ac_points must be 'path' or 'path+b4', got {ac_points!r}")
    extra = np.asarray(get("b4"), np.float64) if ac_points == "path+b4" else None
    return coverage_curves(ridx, get("ee_path"), get("contact_point"), checkpoints, box_lo, box_hi, cell, voxel,
                           offsets=get("ee_path_offsets"), densify=densify, surface_points=surface_points,
                           extra_points=extra)


class CoverageTracker:
    """AC and GC of the successes seen so far, updated batch by batch (used to log them per generation).

    ``box_lo``, ``box_hi``: the operational space (m); ``surface_points``: dense samples of the
    object surface (object frame), for the GC fraction (optional).
    """

    def __init__(self, box_lo, box_hi, cell: float = AC_CELL, voxel: float = GC_VOXEL,
                 surface_points: np.ndarray | None = None) -> None:
        self.box_lo, self.box_hi, self.cell, self.voxel = box_lo, box_hi, cell, voxel
        self._n_cells = n_cells(box_lo, box_hi, cell)
        self._cells = np.zeros(0, np.int64)
        self._voxels = np.zeros((0, 3), np.int64)
        self._surface_points = surface_points
        self._surface = None if surface_points is None else surface_voxels(surface_points, voxel)
        self._snapped = np.zeros((0, 3), np.int64)

    def add(self, paths: Any, contact_points: np.ndarray, offsets: np.ndarray | None = None) -> None:
        """Add successes: their paths (any form of :func:`approach_coverage`) and first contacts (n, 3)."""
        self._cells = np.union1d(self._cells, visited_cells(paths, self.box_lo, self.box_hi, self.cell,
                                                            offsets=offsets))
        cv = contact_voxels(contact_points, self.voxel)
        if len(cv):
            self._voxels = np.unique(np.concatenate([self._voxels, cv]), axis=0)
            if self._surface_points is not None:
                sn = contact_voxels(snap_to_surface(contact_points, self._surface_points), self.voxel)
                self._snapped = np.unique(np.concatenate([self._snapped, sn]), axis=0)

    @property
    def ac(self) -> float:
        """Approach coverage in [0, 1]."""
        return len(self._cells) / self._n_cells

    @property
    def gc(self) -> int:
        """Grasp coverage: voxels holding a first contact."""
        return int(len(self._voxels))

    @property
    def gc_fraction(self) -> float | None:
        """Share of the object's surface voxels holding a first contact (None without a surface)."""
        if self._surface is None or not len(self._surface):
            return None
        return float(_rows_in(self._snapped, self._surface).sum()) / len(self._surface)
