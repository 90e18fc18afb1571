"""Figures (matplotlib Agg, synthetic data, no simulator)."""

import builtins
import subprocess
import sys

import numpy as np
import pytest

matplotlib = pytest.importorskip("matplotlib", reason='matplotlib is not installed (pip install "e2r[viz]")')
matplotlib.use("Agg")

from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.container import BarContainer  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from e2r import metrics
from e2r.analysis import viz  # noqa: E402
from e2r.errors import E2RError  # noqa: E402


def helix_paths(n, length=20, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, length)
    out = []
    for _ in range(n):
        c = rng.uniform(-0.3, 0.3, 3)
        out.append(np.stack([c[0] + 0.1 * np.cos(6 * t), c[1] + 0.1 * np.sin(6 * t), c[2] + 0.5 * t], axis=1))
    return out


def check_png(fig, tmp_path, name="fig.png"):
    path = tmp_path / name
    fig.savefig(path, dpi=60)
    assert path.exists() and path.stat().st_size > 5000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_importing_e2r_and_viz_does_not_import_matplotlib():
    code = "import sys, e2r, e2r.analysis.viz, e2r.metrics; assert 'matplotlib' not in sys.modules, 'imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_missing_matplotlib_is_a_user_error(monkeypatch):
    real = builtins.__import__

    def fake(name, *a, **k):
        if name.startswith("matplotlib"):
            raise ImportError(name)
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", fake)
    with pytest.raises(E2RError, match=r'pip install "e2r\[viz\]"'):
        viz.plot_paths(helix_paths(2))


def test_plot_paths_caps_at_250_and_colours_by_time(tmp_path):
    paths = helix_paths(1000, length=12)
    fig = viz.plot_paths(paths, rng=1)
    assert isinstance(fig, Figure) and len(fig.axes) == 1 and fig.axes[0].name == "3d"
    (coll,) = fig.axes[0].collections
    t = np.asarray(coll.get_array())
    assert t.shape == (250 * 12,)  # 250 of the 1000 paths
    np.testing.assert_allclose(t.reshape(250, 12), np.tile(np.linspace(0, 1, 12), (250, 1)))
    # colour follows time: viridis from purple (start) to yellow (touch)
    rgba = coll.to_rgba(t)
    cmap = matplotlib.colormaps["viridis"]
    np.testing.assert_allclose(rgba[0, :3], cmap(0.0)[:3])
    np.testing.assert_allclose(rgba[11, :3], cmap(1.0)[:3])
    assert rgba[0, 2] > rgba[0, 1] and rgba[11, 1] > rgba[11, 2]  # purple-ish (blue > green), then yellow
    check_png(fig, tmp_path)


def test_plot_paths_keeps_small_sets_whole_and_the_sample_is_reproducible():
    paths = helix_paths(30, length=5)
    (coll,) = viz.plot_paths(paths).axes[0].collections
    assert np.asarray(coll.get_array()).shape == (150,)
    a = viz.sample_paths(helix_paths(600), rng=3)
    b = viz.sample_paths(helix_paths(600), rng=3)
    assert len(a) == 250 and all(np.array_equal(x, y) for x, y in zip(a, b))
    # per-path normalised time for paths of different lengths; NaN padding dropped
    p = np.full((2, 6, 3), np.nan)
    p[0, :3] = 0.1
    p[1, :6] = 0.2
    (coll,) = viz.plot_paths(p).axes[0].collections
    np.testing.assert_allclose(coll.get_array(), np.r_[np.linspace(0, 1, 3), np.linspace(0, 1, 6)])


def test_plot_paths_lines_style_limits_and_given_axes(tmp_path):
    paths = helix_paths(40, length=10)
    flat, off = metrics.as_flat_paths(paths)
    fig = Figure()
    ax = fig.add_subplot(projection="3d")
    lo, hi = np.full(3, -1.0), np.full(3, 1.0)
    out = viz.plot_paths(flat, ax=ax, offsets=off, style="lines", limits=(lo, hi), colorbar=True)
    assert out is fig and len(fig.axes) == 2  # the panel and its colour bar
    (coll,) = ax.collections
    t = np.asarray(coll.get_array())
    assert t.shape == (40 * 9,)  # one value per segment
    fig.draw_without_rendering()  # projects the 3-D segments
    assert len(coll.get_segments()) == 40 * 9
    np.testing.assert_allclose(t[:9], (np.arange(9) + 0.5) / 9)
    assert ax.get_xlim() == pytest.approx((-1, 1)) and ax.get_zlim() == pytest.approx((-1, 1))
    check_png(fig, tmp_path)
    with pytest.raises(E2RError, match="3-D"):
        viz.plot_paths(paths, ax=Figure().add_subplot())


def test_plot_paths_empty():
    fig = viz.plot_paths([])
    assert len(fig.axes) == 1


def test_plot_paths_panels_share_limits(tmp_path):
    data = {"e2r": helix_paths(300, seed=1), "nsmbs": [p * 0.2 for p in helix_paths(20, seed=2)],
            "ns": {"ee_path": np.zeros((0, 3), np.float32), "ee_path_offsets": np.zeros(1, np.int64)}}
    fig = viz.plot_paths_panels(data, rng=0)
    panels = [a for a in fig.axes if a.name == "3d"]
    assert len(panels) == 3 and len(fig.axes) == 4  # + shared colour bar
    assert [a.get_title() for a in panels] == ["E2R: 250 paths", "NSMBS: 20 paths", "NS: 0 paths"]
    assert panels[0].get_xlim() == pytest.approx(panels[1].get_xlim())
    assert panels[0].get_zlim() == pytest.approx(panels[2].get_zlim())
    assert np.asarray(panels[0].collections[0].get_array()).size == 250 * 20
    check_png(fig, tmp_path)


def test_fig1_draws_table_and_object_and_counts_with_grammar(tmp_path):
    obj = np.random.default_rng(0).normal(0.0, 0.03, (200, 3)) + [0.0, 0.0, 0.05]
    scene = {"table": (-0.7, 0.7, -0.7, 0.7, 0.0), "object": obj}
    data = {"e2r": helix_paths(1, seed=1), "ns": helix_paths(3, seed=2)}
    fig = viz.plot_paths_panels(data, rng=0, scene=scene, totals={"e2r": 1, "ns": 7})
    panels = [a for a in fig.axes if a.name == "3d"]
    assert [a.get_title() for a in panels] == ["E2R: 1 path", "NS: 3 paths of 7"]
    for ax in panels:
        assert any(type(c).__name__ == "Poly3DCollection" for c in ax.collections)  # the table top
        assert any(np.asarray(c.get_offsets()).shape == (200, 2) for c in ax.collections)  # the object
        assert ax.get_zlim()[0] <= 0.0  # the table top is inside the box
    assert [t.get_text() for t in panels[0].get_legend().get_texts()] == ["table top", "object"]
    assert viz.count_text(1, "seed") == "1 seed" and viz.count_text(0, "path") == "0 paths"
    check_png(fig, tmp_path)


def bars(ax):
    (c,) = [c for c in ax.containers if isinstance(c, BarContainer)]
    return c


TABLE = {"e2r": {"success_runs": 5, "n_runs": 5, "sizes": [30000, 32000, 35000, 31000, 33000]},
         "nsmbs": {"success_runs": 3, "n_runs": 5, "sizes": [36000, 0, 20000, 0, 40000]},
         "random": {"success_runs": 0, "n_runs": 5, "sizes": [0, 0, 0, 0, 0]}}


def test_plot_success_bars_two_axes(tmp_path):
    fig = viz.plot_success_bars(TABLE)
    a1, a2 = fig.axes
    assert len(a1.patches) == 3 and len(a2.patches) == 3
    assert [p.get_height() for p in a1.patches] == pytest.approx([1.0, 0.6, 0.0])
    assert a2.patches[0].get_height() == pytest.approx(32200)
    # error bars: Wilson for the rate, Student t for the size
    segs = bars(a1).errorbar.lines[2][0].get_segments()
    lo, hi = metrics.wilson_interval(3, 5)
    assert (segs[1][0][1], segs[1][1][1]) == pytest.approx((lo, hi))
    m, slo, shi = metrics.mean_ci(TABLE["e2r"]["sizes"])
    s0 = bars(a2).errorbar.lines[2][0].get_segments()[0]
    assert (s0[0][1], s0[1][1]) == pytest.approx((slo, shi))
    assert [t.get_text() for t in a1.get_xticklabels()] == ["E2R", "NSMBS", "Random"]
    check_png(fig, tmp_path)


def test_plot_success_bars_twin_axes_on_one_ax():
    fig = Figure()
    ax = fig.add_subplot()
    assert viz.plot_success_bars({"e2r": {"success_runs": 1, "n_runs": 1, "sizes": [5]}}, ax=ax) is fig
    assert len(fig.axes) == 2 and len(fig.axes[1].patches) == 1


def test_plot_coverage_curves_mean_and_band(tmp_path):
    grid = np.linspace(0, 1000, 11)
    curves = {
        "e2r": [{"rollouts": grid, "values": grid / 1000 * s} for s in (0.8, 1.0, 1.2)],
        "nsmbs": [{"rollouts": np.array([100.0, 600.0, 1000.0]), "values": np.array([0.1, 0.2, 0.3])},
                  {"rollouts": grid, "values": np.full(11, 0.2)}],
        "ns": [{"rollouts": grid, "values": grid / 2000}],
    }
    fig = viz.plot_coverage_curves(curves, metric="ac", n_grid=101)
    (ax,) = fig.axes
    assert len(ax.lines) == 3
    assert len([c for c in ax.collections if isinstance(c, PolyCollection)]) == 2  # no band with one seed
    x, y = ax.lines[0].get_data()
    np.testing.assert_allclose(x, np.linspace(0, 1000, 101))
    np.testing.assert_allclose(y, x / 1000)  # mean of 0.8, 1.0, 1.2 times the ramp
    _, y1 = ax.lines[1].get_data()
    # seed 1 is taken as 0 at rollout 0, before its first point (rollout 100)
    assert y1[0] == pytest.approx(0.1) and y1[5] == pytest.approx((0.05 + 0.2) / 2) and y1[10] == pytest.approx(0.15)
    assert ax.get_ylabel().startswith("approach coverage")
    check_png(fig, tmp_path)


def test_plot_coverage_curves_from_coverage_curves_output():
    rng = np.random.default_rng(0)
    seeds = []
    for s in range(3):
        n = 40
        ridx = rng.choice(1000, n, replace=False)
        paths = [rng.uniform(0, 0.4, (5, 3)) for _ in range(n)]
        cps = np.arange(0, 1001, 50)
        seeds.append(metrics.coverage_curves(ridx, paths, rng.normal(0, 0.02, (n, 3)), cps, np.zeros(3), np.full(3, 0.4)))
    fig = viz.plot_coverage_curves({"e2r": seeds}, metric="gc")
    (ax,) = fig.axes
    _, y = ax.lines[0].get_data()
    assert (np.diff(y) >= -1e-12).all() and y[-1] == pytest.approx(np.mean([c["gc"][-1] for c in seeds]))
    with pytest.raises(E2RError, match="'ac'"):
        viz.plot_coverage_curves({"e2r": [{"rollouts": [0, 1], "gc": [0, 1]}]}, metric="ac")
