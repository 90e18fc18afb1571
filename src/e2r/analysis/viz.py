"""Figures of the paper, drawn with matplotlib (an optional dependency: ``pip install "e2r[viz]"``).

* :func:`plot_paths`, :func:`plot_paths_panels`: Fig. 1, end-effector paths up to first touch in 3-D,
  coloured by per-path normalised time (viridis: purple at the start, yellow at the touch).
* :func:`plot_success_bars`: Fig. 3, run success rate (Wilson interval) and repertoire size
  (mean, Student-t interval) per algorithm.
* :func:`plot_coverage_curves`: Fig. 4, AC or GC against rollouts, mean and standard-deviation band
  per algorithm.

matplotlib is imported inside the functions only. New figures are ``matplotlib.figure.Figure``
objects (no pyplot, no global state, no GUI backend): save them with ``fig.savefig(path)``; to show
one interactively, pass an ``ax`` from ``pyplot.subplots`` instead. Every function returns the figure.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from e2r import metrics
from e2r.errors import E2RError

log = logging.getLogger(__name__)

N_PATHS = 250
"""Paths drawn per panel in Fig. 1."""

ALGO_LABELS = {"e2r": "E2R", "nsmbs": "NSMBS", "ns": "NS", "random": "Random"}
METRIC_LABELS = {"ac": "approach coverage (AC)", "gc": "grasp coverage (GC, voxels)",
                 "gc_fraction": "grasp coverage (GC, fraction of surface voxels)", "successes": "successes"}


def _mpl():
    """matplotlib, or an E2RError saying how to install it."""
    try:
        import matplotlib
        from matplotlib.figure import Figure  # noqa: F401
    except ImportError:
        raise E2RError('plotting needs matplotlib: pip install "e2r[viz]"') from None
    return matplotlib


def _label(algo: str) -> str:
    return ALGO_LABELS.get(algo, algo)


def _colors(names: Sequence[str]) -> dict[str, Any]:
    """One tab10 colour per algorithm, fixed for the known ones so figures agree with each other."""
    import matplotlib

    cmap = matplotlib.colormaps["tab10"]
    known = list(ALGO_LABELS)
    out, k = {}, len(known)
    for name in names:
        if name in known:
            out[name] = cmap(known.index(name))
        else:
            out[name] = cmap(k % 10)
            k += 1
    return out


def _rng(rng) -> np.random.Generator:
    """None -> seed 0, so that figures are reproducible."""
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(0 if rng is None else rng)


def sample_paths(paths: Any, n: int = N_PATHS, rng=None, *, offsets=None) -> list[np.ndarray]:
    """Up to ``n`` paths drawn without replacement (in their original order), NaN rows removed."""
    ps = metrics.split_paths(paths, offsets)
    if len(ps) > n:
        keep = np.sort(_rng(rng).choice(len(ps), size=n, replace=False))
        ps = [ps[i] for i in keep]
    ps = [np.asarray(p, np.float64) for p in ps]
    return [p[np.all(np.isfinite(p), axis=1)] for p in ps]


def path_limits(paths_list: Sequence[Any], margin: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """Common ``(lo (3,), hi (3,))`` bounds (m) of several path sets (any path form), plus ``margin``."""
    los, his = [], []
    for paths in paths_list:
        flat, _ = metrics.as_flat_paths(paths)
        flat = np.asarray(flat, np.float64)
        flat = flat[np.all(np.isfinite(flat), axis=1)]
        if len(flat):
            los.append(flat.min(axis=0))
            his.append(flat.max(axis=0))
    if not los:
        return np.full(3, -0.5), np.full(3, 0.5)
    return np.min(los, axis=0) - margin, np.max(his, axis=0) + margin


def _time(p: np.ndarray) -> np.ndarray:
    """Per-path normalised time in [0, 1] of each point (0 for a single point)."""
    return np.linspace(0.0, 1.0, len(p)) if len(p) > 1 else np.zeros(len(p))


def draw_scene(ax, scene: Mapping[str, Any] | None, lo: np.ndarray, hi: np.ndarray) -> None:
    """Reference geometry on a 3-D axes: the table top (``scene["table"] = (x0, x1, y0, y1, z)``,
    world frame, m; drawn clipped to the axes box ``lo``..``hi``) as a translucent brown rectangle
    and the object at rest (``scene["object"]``: (k, 3) world points) as light grey dots."""
    if not scene:
        return
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    table = scene.get("table")
    if table is not None:
        x0, x1, y0, y1, z = (float(v) for v in table)
        x0, x1, y0, y1 = max(x0, lo[0]), min(x1, hi[0]), max(y0, lo[1]), min(y1, hi[1])
        if x0 < x1 and y0 < y1 and lo[2] <= z <= hi[2]:
            quad = [[(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)]]
            ax.add_collection3d(Poly3DCollection(quad, facecolors=(0.55, 0.4, 0.25, 0.18),
                                                 edgecolors=(0.45, 0.3, 0.2, 0.5), linewidths=0.6))
    pts = scene.get("object")
    if pts is not None and len(pts):
        pts = np.asarray(pts, np.float64).reshape(-1, 3)
        ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c="0.45", s=0.6, alpha=0.35, linewidths=0, depthshade=False)


def plot_paths(paths: Any, ax=None, n: int = N_PATHS, rng=None, *, offsets=None, limits=None,
               style: str = "points", cmap: str = "viridis", size: float = 1.0, alpha: float = 0.8,
               linewidth: float = 0.6, title: str | None = None, colorbar: bool = False,
               scene: Mapping[str, Any] | None = None):
    """Fig. 1 panel: up to ``n`` randomly sampled end-effector paths (world frame, m) in 3-D.

    ``paths``: list of ``(len_i, 3)`` arrays, flat array + ``offsets``, or a Repertoire. Each point
    (``style="points"``, one scatter) or segment (``style="lines"``, one Line3DCollection) is
    coloured by its path's normalised time (0 at the start, 1 at the touch) through ``cmap``
    (vmin 0, vmax 1). ``limits=(lo, hi)`` fixes the axes (share them across panels); else the
    sampled paths' bounds. ``ax`` must be a 3-D axes (``projection="3d"``). ``rng``: Generator or
    seed (None -> 0). ``scene``: reference geometry drawn under the paths (see :func:`draw_scene`).
    Returns the figure.
    """
    _mpl()
    from matplotlib.figure import Figure

    if style not in ("points", "lines"):
        raise E2RError(f"style must be 'points' or 'lines', got {style!r}")
    if ax is None:
        fig = Figure(figsize=(5, 4.5), layout="constrained")
        ax = fig.add_subplot(projection="3d")
    elif getattr(ax, "name", None) != "3d":
        raise E2RError('plot_paths needs a 3-D axes: fig.add_subplot(projection="3d")')
    fig = ax.figure
    ps = [p for p in sample_paths(paths, n, rng, offsets=offsets) if len(p)]
    if style == "points":
        pts = np.concatenate(ps) if ps else np.zeros((0, 3))
        t = np.concatenate([_time(p) for p in ps]) if ps else np.zeros(0)
        mappable = ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=t, cmap=cmap, vmin=0.0, vmax=1.0, s=size,
                              alpha=alpha, linewidths=0, depthshade=False)
    else:
        from mpl_toolkits.mplot3d.art3d import Line3DCollection

        segs = [np.stack([p[:-1], p[1:]], axis=1) for p in ps if len(p) > 1]
        tseg = [0.5 * (_time(p)[:-1] + _time(p)[1:]) for p in ps if len(p) > 1]
        coll = Line3DCollection(np.concatenate(segs) if segs else np.zeros((0, 2, 3)), cmap=cmap,
                                linewidths=linewidth, alpha=alpha)
        coll.set_array(np.concatenate(tseg) if tseg else np.zeros(0))
        coll.set_clim(0.0, 1.0)
        mappable = ax.add_collection3d(coll) or coll
    if limits is not None:
        lo, hi = (np.asarray(v, np.float64).reshape(3) for v in limits)
    else:
        lo, hi = path_limits([ps]) if ps else (np.full(3, -0.5), np.full(3, 0.5))
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(np.maximum(hi - lo, 1e-6)), zoom=0.8)  # room for the axis labels
    draw_scene(ax, scene, lo, hi)
    ax.set_xlabel("x (m)", labelpad=2)
    ax.set_ylabel("y (m)", labelpad=2)
    ax.set_zlabel("z (m)", labelpad=2)
    ax.tick_params(labelsize=7, pad=0)
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(4))
    if title is not None:
        ax.set_title(title, fontsize=10)
    if not ps:
        ax.text2D(0.5, 0.5, "no successful path", transform=ax.transAxes, ha="center", va="center")
    if colorbar:
        fig.colorbar(mappable, ax=ax, shrink=0.6, label="normalised time to touch")
    log.debug("plot_paths: %d paths drawn", len(ps))
    return fig


def count_text(n: int, noun: str) -> str:
    """``"1 path"``, ``"2 paths"``, ``"0 paths"``."""
    return f"{n:,} {noun}" + ("" if n == 1 else "s")


def plot_paths_panels(paths_by_algo: Mapping[str, Any], n: int = N_PATHS, rng=None, *, limits=None,
                      ncols: int | None = None, style: str = "points", colorbar: bool = True,
                      scene: Mapping[str, Any] | None = None, totals: Mapping[str, int] | None = None, **kwargs):
    """Fig. 1: one :func:`plot_paths` panel per algorithm (``paths_by_algo``: name -> paths), with
    shared axis limits (``limits``, else the bounds of all the paths and of the object in
    ``scene``), the table top and object drawn for reference (``scene``, see :func:`draw_scene`).
    Each panel title counts the paths drawn (and, with ``totals``: name -> successes, of how many).
    Returns the figure."""
    _mpl()
    from matplotlib.figure import Figure

    names = list(paths_by_algo)
    if not names:
        raise E2RError("plot_paths_panels: nothing to plot")
    if limits is None:
        groups = [paths_by_algo[k] for k in names]
        if scene and scene.get("object") is not None and len(scene["object"]):
            groups.append([np.asarray(scene["object"], np.float64).reshape(-1, 3)])
        limits = path_limits(groups)
        if scene and scene.get("table") is not None:  # show the table top under the paths
            lo, hi = (np.array(v, np.float64) for v in limits)
            lo[2] = min(lo[2], float(scene["table"][4]) - 0.02)
            limits = (lo, hi)
    ncols = ncols or min(len(names), 4)
    nrows = -(-len(names) // ncols)
    fig = Figure(figsize=(4.4 * ncols + (1.0 if colorbar else 0), 4.4 * nrows), layout="constrained")
    gen = _rng(rng)
    axes = []
    for i, name in enumerate(names):
        ax = fig.add_subplot(nrows, ncols, i + 1, projection="3d")
        drawn = len(sample_paths(paths_by_algo[name], n, np.random.default_rng(0)))
        title = f"{_label(name)}: {count_text(drawn, 'path')}"
        if totals is not None and name in totals and totals[name] != drawn:
            title += f" of {totals[name]:,}"
        plot_paths(paths_by_algo[name], ax=ax, n=n, rng=gen, limits=limits, style=style, title=title, scene=scene,
                   **kwargs)
        axes.append(ax)
    if colorbar:
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize

        sm = ScalarMappable(Normalize(0.0, 1.0), cmap=kwargs.get("cmap", "viridis"))
        fig.colorbar(sm, ax=axes, shrink=0.55, pad=0.04, aspect=25, label="time along the path (0 start, 1 touch)")
    if scene:
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        handles = [Patch(facecolor=(0.55, 0.4, 0.25, 0.3), edgecolor=(0.45, 0.3, 0.2, 0.6), label="table top")]
        if scene.get("object") is not None:
            handles.append(Line2D([], [], ls="", marker="o", ms=3, color="0.45", label="object"))
        axes[0].legend(handles=handles, loc="upper left", fontsize=7, frameon=False)
    return fig


def plot_success_bars(table: Mapping[str, Mapping[str, Any]], ax=None, confidence: float = 0.95):
    """Fig. 3: per algorithm, the run success rate with its Wilson interval and the repertoire size
    (mean over runs with its Student-t interval; intervals need >= 2 runs).

    ``table``: name -> ``{"success_runs": int, "n_runs": int, "sizes": [repertoire size per run]}``
    (include the failed runs' zeros in ``sizes`` to average over all runs, as the paper does).
    ``ax``: None (new figure, two side-by-side axes), a pair of axes, or one axes (the sizes then go
    on a twin y axis, bars side by side). Returns the figure.
    """
    _mpl()
    from matplotlib.figure import Figure

    names = list(table)
    if not names:
        raise E2RError("plot_success_bars: nothing to plot")
    rate, rate_err, size, size_err = [], [], [], []
    for name in names:
        row = table[name]
        k, n = int(row["success_runs"]), int(row["n_runs"])
        lo, hi = metrics.wilson_interval(k, n, confidence)
        rate.append(k / n)
        rate_err.append((k / n - lo, hi - k / n))
        sizes = list(row.get("sizes", []))
        if sizes:
            m, slo, shi = metrics.mean_ci(sizes, confidence)
            err = (0.0, 0.0) if np.isnan(slo) else (max(m - slo, 0.0), max(shi - m, 0.0))
        else:
            m, err = 0.0, (0.0, 0.0)
        size.append(m)
        size_err.append(err)
    rate_err = np.asarray(rate_err).T
    size_err = np.asarray(size_err).T
    colors = _colors(names)
    col = [colors[k] for k in names]
    x = np.arange(len(names))
    labels = [_label(k) for k in names]
    pct = int(round(confidence * 100))
    if ax is None:
        fig = Figure(figsize=(4 + 1.2 * len(names), 3.5), layout="constrained")
        a1, a2 = fig.subplots(1, 2)
        twin = False
    elif isinstance(ax, (list, tuple, np.ndarray)):
        a1, a2 = ax
        fig, twin = a1.figure, False
    else:
        a1, fig, twin = ax, ax.figure, True
        a2 = a1.twinx()
    width = 0.38 if twin else 0.7
    off = width / 2 if twin else 0.0
    a1.bar(x - off, rate, width, yerr=rate_err, color=col, capsize=4, edgecolor="black", linewidth=0.5)
    a1.set_ylim(0.0, 1.05)
    a1.set_ylabel(f"run success rate ({pct}% Wilson CI)")
    a1.set_xticks(x, labels)
    a2.bar(x + off, size, width, yerr=size_err, color=col, capsize=4, edgecolor="black", linewidth=0.5,
           hatch="//" if twin else None, alpha=0.6 if twin else 1.0)
    a2.set_ylabel(f"repertoire size (mean, {pct}% CI)")
    a2.set_ylim(bottom=0.0)
    if twin:
        from matplotlib.patches import Patch

        a1.legend(handles=[Patch(facecolor="white", edgecolor="black", label="success rate"),
                           Patch(facecolor="white", edgecolor="black", hatch="//", label="repertoire size")],
                  loc="upper right", fontsize="small")
    else:
        a2.set_xticks(x, labels)
        a1.set_title("success rate")
        a2.set_title("repertoire size")
    return fig


def _curve(c: Mapping[str, Any], metric: str) -> tuple[np.ndarray, np.ndarray]:
    """``(rollouts, values)`` of one per-seed curve: ``{"rollouts", "values"}`` or a
    :func:`e2r.metrics.coverage_curves` result (``metric`` key)."""
    if "values" in c:
        v = c["values"]
    elif metric in c:
        v = c[metric]
    else:
        raise E2RError(f"a curve has neither 'values' nor {metric!r} (keys: {sorted(c)})")
    r = np.asarray(c["rollouts"], np.float64).reshape(-1)
    v = np.asarray(v, np.float64).reshape(-1)
    if r.shape != v.shape or len(r) == 0:
        raise E2RError(f"a curve needs as many rollouts as values (got {r.shape} and {v.shape})")
    order = np.argsort(r, kind="stable")
    return r[order], v[order]


def interpolate_curves(curves: Sequence[Mapping[str, Any]], metric: str = "ac", grid: np.ndarray | None = None,
                       n_grid: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Per-seed curves on a common rollout grid -> ``(grid (g,), values (s, g))`` (linear
    interpolation). Default grid: ``n_grid`` points from 0 to the shortest seed's last rollout (so no
    seed is extrapolated). The metrics are cumulative: a curve is taken as 0 at rollout 0 when its
    first point is later."""
    cs = [_curve(c, metric) for c in curves]
    if not cs:
        raise E2RError("no curve to interpolate")
    if grid is None:
        grid = np.linspace(0.0, min(r[-1] for r, _ in cs), n_grid)
    grid = np.asarray(grid, np.float64)
    vals = []
    for r, v in cs:
        if r[0] > 0:
            r, v = np.r_[0.0, r], np.r_[0.0, v]
        vals.append(np.interp(grid, r, v))
    return grid, np.asarray(vals)


def plot_coverage_curves(curves: Mapping[str, Sequence[Mapping[str, Any]]], metric: str = "ac", ax=None, *,
                         grid: np.ndarray | None = None, n_grid: int = 200, band: bool = True):
    """Fig. 4: ``metric`` (``"ac"``, ``"gc"``, ``"gc_fraction"``, ``"successes"``) against rollouts:
    per algorithm, the mean over seeds (one line) and a mean +- standard deviation band (sample std,
    ddof=1; no band with one seed).

    ``curves``: name -> list of per-seed curves, each ``{"rollouts": (k,), "values": (k,)}`` or a
    :func:`e2r.metrics.coverage_curves` result; interpolated with :func:`interpolate_curves` (per
    algorithm, onto ``grid`` if given). Returns the figure.
    """
    _mpl()
    from matplotlib.figure import Figure

    names = [k for k in curves if len(curves[k])]
    if not names:
        raise E2RError("plot_coverage_curves: nothing to plot")
    if ax is None:
        fig = Figure(figsize=(5.5, 3.8), layout="constrained")
        ax = fig.add_subplot()
    fig = ax.figure
    colors = _colors(names)
    for name in names:
        g, vals = interpolate_curves(curves[name], metric, grid, n_grid)
        mean = vals.mean(axis=0)
        ax.plot(g, mean, color=colors[name], label=f"{_label(name)} (n={len(vals)})", linewidth=1.5)
        if band and len(vals) > 1:
            sd = vals.std(axis=0, ddof=1)
            ax.fill_between(g, mean - sd, mean + sd, color=colors[name], alpha=0.2, linewidth=0)
    ax.set_xlabel("rollouts")
    ax.set_ylabel(METRIC_LABELS.get(metric, metric))
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    ax.legend(loc="best", fontsize="small")
    return fig
