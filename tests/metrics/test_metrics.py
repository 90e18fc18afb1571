"""Repertoire metrics on synthetic data with known answers (pure numpy, no simulator)."""

import math

import numpy as np
import pytest

from e2r import metrics as M
from e2r.errors import E2RError

LO, HI = np.zeros(3), np.array([0.4, 0.04, 0.04])  # 10 x 1 x 1 cells of 4 cm


def line(x0, x1, step=0.01, y=0.02, z=0.02):
    x = np.arange(x0, x1 + 1e-12, step)
    return np.stack([x, np.full_like(x, y), np.full_like(x, z)], axis=1)


# ---------------------------------------------------------------------------------------------- success


def test_run_success_size_and_first_success():
    assert M.run_success(1) and not M.run_success(0)
    assert M.repertoire_size(np.arange(7)) == 7
    assert M.repertoire_size({"successes": 3}) == 3
    assert M.rollouts_to_first_success(np.array([40, 12, 99])) == 13
    assert M.rollouts_to_first_success(np.array([], np.int64)) is None
    assert M.rollouts_to_first_success([]) is None
    assert M.rollouts_to_first_success({"first_success_rollout": 0}) == 1
    assert M.rollouts_to_first_success({"first_success_rollout": None}) is None
    recs = [{"rollouts": 10, "first_success_rollout": None}, {"rollouts": 20, "first_success_rollout": 14},
            {"rollouts": 30, "first_success_rollout": 14}]
    assert M.rollouts_to_first_success(recs) == 15
    assert M.rollouts_to_first_success(recs[:1]) is None


def test_read_metrics_jsonl_drops_torn_last_line(tmp_path):
    (tmp_path / "metrics.jsonl").write_text('{"rollouts": 10}\n{"rollouts": 20}\n{"roll')
    assert [r["rollouts"] for r in M.read_metrics_jsonl(tmp_path)] == [10, 20]
    with pytest.raises(E2RError):
        M.read_metrics_jsonl(tmp_path / "nope")


# ---------------------------------------------------------------------------------------------- AC


def test_straight_line_visits_known_cells():
    assert M.grid_shape(LO, HI) == (10, 1, 1) and M.n_cells(LO, HI) == 10
    assert M.approach_coverage([line(0.01, 0.39)], LO, HI) == pytest.approx(1.0)
    assert M.approach_coverage([line(0.01, 0.19)], LO, HI) == pytest.approx(0.5)
    np.testing.assert_array_equal(M.visited_cells([line(0.05, 0.15)], LO, HI), [1, 2, 3])
    # other axes: id = i + nx * (j + ny * k)
    lo, hi = np.zeros(3), np.full(3, 0.12)
    ids = M.cell_ids(np.array([[0.01, 0.05, 0.09], [0.11, 0.11, 0.11]]), lo, hi)
    np.testing.assert_array_equal(ids, [0 + 3 * (1 + 3 * 2), 2 + 3 * (2 + 3 * 2)])
    np.testing.assert_allclose(M.cell_centers(ids, lo, hi), [[0.02, 0.06, 0.10], [0.10, 0.10, 0.10]])


def test_points_on_cell_boundaries_go_to_the_upper_cell_and_the_top_face_to_the_last():
    x = np.array([0.0, 0.04, 0.08, 0.12, 0.16, 0.36, 0.4])  # 0.12 / 0.04 = 2.9999999999999996 in floats
    pts = np.stack([x, np.zeros_like(x), np.full_like(x, 0.04)], axis=1)
    np.testing.assert_array_equal(M.cell_ids(pts, LO, HI), [0, 1, 2, 3, 4, 9, 9])


def test_points_outside_the_box_and_nan_are_ignored():
    p = np.array([[-0.001, 0.02, 0.02], [0.401, 0.02, 0.02], [0.1, 0.05, 0.02], [0.1, 0.02, -1.0],
                  [np.nan, 0.02, 0.02], [0.1, 0.02, 0.02]])
    np.testing.assert_array_equal(M.cell_ids(p, LO, HI), [-1, -1, -1, -1, -1, 2])
    assert M.approach_coverage([p], LO, HI) == pytest.approx(0.1)
    assert M.approach_coverage([p[:5]], LO, HI) == 0.0
    assert M.approach_coverage([], LO, HI) == 0.0


def test_extent_not_a_multiple_of_the_cell_gets_a_truncated_last_cell():
    lo, hi = np.zeros(3), np.array([0.1, 0.04, 0.04])
    assert M.grid_shape(lo, hi) == (3, 1, 1)
    np.testing.assert_array_equal(M.cell_ids([[0.099, 0.0, 0.0], [0.1, 0.0, 0.0]], lo, hi), [2, 2])
    assert M.grid_shape(LO, HI, cell=0.02) == (20, 2, 2)


def test_densify_fills_skipped_cells_within_a_path_only():
    fast = np.array([[0.01, 0.02, 0.02], [0.39, 0.02, 0.02]])
    assert M.approach_coverage([fast], LO, HI) == pytest.approx(0.2)
    assert M.approach_coverage([fast], LO, HI, densify=True) == pytest.approx(1.0)
    # two one-point paths: nothing to interpolate between paths
    two = [fast[:1], fast[1:]]
    assert M.approach_coverage(two, LO, HI, densify=True) == pytest.approx(0.2)
    # a segment from outside the box into it counts its inside part
    enter = np.array([[-0.5, 0.02, 0.02], [0.03, 0.02, 0.02]])
    assert M.approach_coverage([enter], LO, HI) == pytest.approx(0.1)
    assert M.approach_coverage([enter], LO, HI, densify=True) == pytest.approx(0.1)
    # NaN padding (Outcomes.ee_path) does not break interpolation
    padded = np.full((1, 4, 3), np.nan)
    padded[0, :2] = fast
    assert M.approach_coverage(padded, LO, HI, densify=True) == pytest.approx(1.0)


def test_path_forms_agree():
    paths = [line(0.01, 0.09), line(0.21, 0.25), line(0.33, 0.33)]
    flat = np.concatenate(paths).astype(np.float32)
    off = np.array([0, 9, 14, 15])
    a = M.visited_cells(paths, LO, HI)
    np.testing.assert_array_equal(M.visited_cells(flat, LO, HI, offsets=off), a)
    np.testing.assert_array_equal(M.visited_cells({"ee_path": flat, "ee_path_offsets": off}, LO, HI), a)
    np.testing.assert_array_equal(M.visited_cells(paths[0], LO, HI), [0, 1, 2])  # one (len, 3) array = one path
    assert len(M.split_paths(flat, off)) == 3
    with pytest.raises(E2RError):
        M.visited_cells(flat, LO, HI, offsets=np.array([0, 9, 20]))


def test_bad_box_or_cell_is_a_user_error():
    with pytest.raises(E2RError, match="box_hi > box_lo"):
        M.approach_coverage([line(0.0, 0.1)], HI, LO)
    with pytest.raises(E2RError, match="cell"):
        M.approach_coverage([line(0.0, 0.1)], LO, HI, cell=0.0)


def test_chunking_does_not_change_the_result(monkeypatch):
    rng = np.random.default_rng(1)
    paths = [rng.uniform(-0.05, 0.45, size=(rng.integers(1, 30), 3)) for _ in range(200)]
    box = (np.full(3, -0.02), np.full(3, 0.42))
    ref = M.visited_cells(paths, *box, cell=0.04, densify=True)
    monkeypatch.setattr(M.coverage, "_CHUNK_POINTS", 37)
    np.testing.assert_array_equal(M.visited_cells(paths, *box, cell=0.04, densify=True), ref)


# ---------------------------------------------------------------------------------------------- GC


def test_grasp_coverage_counts_voxels_anchored_at_the_origin():
    cp = np.array([[0.001, 0.001, 0.001], [0.009, 0.009, 0.009],  # same voxel (0, 0, 0)
                   [0.01, 0.0, 0.0],  # boundary -> upper voxel (1, 0, 0)
                   [-0.001, 0.0, 0.0],  # voxel (-1, 0, 0)
                   [0.03, 0.03, 0.03],  # 0.03 / 0.01 = 2.9999999999999996 -> (3, 3, 3)
                   [np.nan, np.nan, np.nan]])  # no contact
    np.testing.assert_array_equal(M.contact_voxels(cp), [[-1, 0, 0], [0, 0, 0], [1, 0, 0], [3, 3, 3]])
    assert M.grasp_coverage(cp) == {"count": 4, "fraction": None, "n_surface": None, "off_surface": None,
                                    "on_surface": None}
    assert M.grasp_coverage(cp, voxel=0.1)["count"] == 2
    assert M.grasp_coverage(np.zeros((0, 3)))["count"] == 0


def cube_obj_text():
    """A unit cube as two OBJ objects, quads with v/vt/vn syntax and negative indices."""
    v = "\n".join(f"v {x} {y} {z}" for x in (0, 1) for y in (0, 1) for z in (0, 1))  # index = 4x + 2y + z + 1
    return f"""# unit cube
mtllib cube.mtl
o bottom_and_sides
{v}
vt 0 0
vn 0 0 1
f 1/1/1 3/1/1 7/1/1 5/1/1
f 2//1 6//1 8//1 4//1
o rest
g more
f -8 -7 -5 -6
f 5 7 8 6
usemtl foo
s off
f 1/1 5/1 6/1 2/1
f 3 4 8 7
"""


def test_read_obj_and_unit_cube_surface_voxels(tmp_path):
    path = tmp_path / "cube.obj"
    path.write_text(cube_obj_text())
    v, f = M.read_obj(path)
    assert v.shape == (8, 3) and f.shape == (12, 3) and f.min() == 0 and f.max() == 7
    assert M.triangle_areas(v, f).sum() == pytest.approx(6.0)
    pts = M.sample_mesh_surface(v, f, 5000, rng=0)
    assert pts.shape == (5000, 3)
    on_face = np.isclose(pts, 0.0) | np.isclose(pts, 1.0)
    assert on_face.any(axis=1).all() and (pts >= -1e-12).all() and (pts <= 1 + 1e-12).all()
    # a 5 cm cube (kept inside its 5 x 5 x 5 voxel block) crosses 5^3 - 3^3 = 98 voxels of 1 cm
    cube = v * 0.0498 + 0.0001
    assert len(M.mesh_surface_voxels(cube, f, 0.01)) == 98
    sv = M.surface_voxels(M.sample_mesh_surface(cube, f, 20000, rng=1), 0.01)
    assert len(sv) == 98 and sv.min() == 0 and sv.max() == 4
    # contacts: two on the surface (one voxel twice), one inside the cube
    cp = np.array([[0.0001, 0.02, 0.02], [0.0002, 0.021, 0.025], [0.0499, 0.0499, 0.0499], [0.025, 0.025, 0.025]])
    gc = M.grasp_coverage(cp, 0.01, surface_points=M.sample_mesh_surface(cube, f, 20000, rng=2))
    assert gc["count"] == 3 and gc["n_surface"] == 98 and gc["off_surface"] == 1
    assert gc["on_surface"] == 2  # the reading that leaves out the voxel the surface does not cross
    # the fraction snaps each contact to the nearest surface sample: the inner one lands on a face voxel
    assert gc["fraction"] == pytest.approx(3 / 98)


def test_read_obj_errors(tmp_path):
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 0\nf 1 2 3\n")
    with pytest.raises(E2RError, match="bad.obj:3"):
        M.read_obj(bad)
    with pytest.raises(E2RError, match="cannot read"):
        M.read_obj(tmp_path / "missing.obj")


def test_sample_mesh_surface_is_area_weighted():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 5], [3, 0, 5], [0, 1, 5]], float)
    f = np.array([[0, 1, 2], [3, 4, 5]])  # areas 0.5 and 1.5, at z = 0 and z = 5
    pts = M.sample_mesh_surface(v, f, 40000, rng=np.random.default_rng(3))
    assert np.mean(pts[:, 2] > 1) == pytest.approx(0.75, abs=0.01)
    low = pts[pts[:, 2] < 1]
    assert (low[:, 0] + low[:, 1] <= 1 + 1e-12).all()  # inside the triangle
    assert np.mean(low[:, 0] < 0.5) == pytest.approx(0.75, abs=0.02)  # uniform: area of x < 1/2 is 3/4
    with pytest.raises(E2RError):
        M.sample_mesh_surface(v, np.zeros((0, 3), int), 10)


# ---------------------------------------------------------------------------------------------- curves


def synthetic_run(n=300, seed=0):
    rng = np.random.default_rng(seed)
    ridx = np.sort(rng.choice(5000, size=n, replace=False))
    rng.shuffle(ridx)  # the order of successes must not matter
    paths = [rng.uniform(-0.1, 0.5, size=(rng.integers(1, 20), 3)) for _ in range(n)]
    cp = rng.normal(0.0, 0.03, size=(n, 3))
    cp[rng.random(n) < 0.05] = np.nan
    return ridx, paths, cp


@pytest.mark.parametrize("densify", [False, True])
def test_coverage_curves_match_recomputation_and_are_monotone(densify):
    ridx, paths, cp = synthetic_run()
    box = (np.zeros(3), np.full(3, 0.4))
    cps = np.sort([0, 1, 100, 1000, int(np.sort(ridx)[10]), int(np.sort(ridx)[10]) + 1, 2500, 5000, 10**6])
    surf = np.random.default_rng(9).uniform(-0.05, 0.05, size=(3000, 3))
    cur = M.coverage_curves(ridx, paths, cp, cps, *box, 0.04, 0.01, densify=densify, surface_points=surf)
    assert set(cur) == {"rollouts", "successes", "ac", "gc", "gc_fraction", "gc_on_surface"}
    for key in ("successes", "ac", "gc", "gc_fraction", "gc_on_surface"):
        assert cur[key].shape == cps.shape and (np.diff(cur[key]) >= 0).all()
    for i, c in enumerate(cps):
        keep = ridx < c
        assert cur["successes"][i] == keep.sum()
        sub = [p for p, k in zip(paths, keep) if k]
        assert cur["ac"][i] == pytest.approx(M.approach_coverage(sub, *box, 0.04, densify=densify))
        gc = M.grasp_coverage(cp[keep], 0.01, surface_points=surf)
        assert cur["gc"][i] == gc["count"]
        assert cur["gc_fraction"][i] == pytest.approx(gc["fraction"])
        assert cur["gc_on_surface"][i] == gc["on_surface"]
    assert cur["successes"][0] == 0 and cur["ac"][0] == 0 and cur["gc"][0] == 0
    assert cur["successes"][-1] == len(ridx)


def test_repertoire_curves_from_repertoire_arrays():
    ridx, paths, cp = synthetic_run(50, seed=4)
    flat, off = M.as_flat_paths(paths)
    rep = {"rollout_index": ridx, "ee_path": flat.astype(np.float32), "ee_path_offsets": off, "contact_point": cp}
    box = (np.zeros(3), np.full(3, 0.4))
    cur = M.repertoire_curves(rep, None, *box, n_checkpoints=10, budget=5000)
    np.testing.assert_array_equal(cur["rollouts"], np.arange(0, 5001, 500))
    assert cur["successes"][-1] == 50
    assert cur["ac"][-1] == pytest.approx(M.approach_coverage(rep, *box))


def test_ac_readings_by_hand():
    """The paper's "volume of 4 cm^3": the default reads 4 cm edges; AC_CELL_4CM3 reads a 4 cm^3
    cube, 4e-6 ** (1/3) = 1.5874 cm edges. A box 0.4 x 0.04 x 0.04 m has 10 cells of 4 cm and
    ceil(0.4 / 0.015874) x ceil(0.04 / 0.015874)^2 = 26 x 3 x 3 = 234 of the other. A path from
    x = 0.01 to 0.09 at y = z = 0.02 (step 1 cm) visits 4 cm cells 0, 1, 2 (3 / 10), and 1.5874 cm
    cells x 0..5 (6 / 234, floor(0.09 / 0.015874) = 5) in row y = z = 1."""
    assert M.AC_CELL_4CM3 == pytest.approx(0.01587401052, rel=1e-9)
    assert M.AC_CELL_4CM3 ** 3 == pytest.approx(4e-6, rel=1e-12)
    p = [line(0.01, 0.09)]
    assert M.n_cells(LO, HI, M.AC_CELL_4CM3) == 234
    assert M.approach_coverage(p, LO, HI) == pytest.approx(3 / 10)
    assert M.approach_coverage(p, LO, HI, M.AC_CELL_4CM3) == pytest.approx(6 / 234)
    ids = M.visited_cells(p, LO, HI, M.AC_CELL_4CM3)
    np.testing.assert_array_equal(ids, [i + 26 * (1 + 3 * 1) for i in range(6)])


def test_ac_extra_points_count_the_half_way_pose():
    """AC over the path up to touch, plus each success's b4 (the pose at T/2): path 1 is x 0.01 to
    0.09 (cells 0-2) with b4 at x = 0.35 (cell 8, past its touch); path 2 is x 0.21 to 0.25
    (cells 5, 6) with b4 at x = 0.22 (cell 5, already on its path); a NaN b4 counts nothing. Cells
    {0, 1, 2, 5, 6} = 5 / 10 without, {0, 1, 2, 5, 6, 8} = 6 / 10 with. Curves: success 2 (at
    rollout 7) brings cells 5, 6 and its b4 nothing more; success 1 (rollout 3) brings 0, 1, 2, 8."""
    paths = [line(0.01, 0.09), line(0.21, 0.25)]
    b4 = np.array([[0.35, 0.02, 0.02], [0.22, 0.02, 0.02]])
    assert M.approach_coverage(paths, LO, HI) == pytest.approx(0.5)
    assert M.approach_coverage(paths, LO, HI, extra_points=b4) == pytest.approx(0.6)
    np.testing.assert_array_equal(M.visited_cells(paths, LO, HI, extra_points=b4), [0, 1, 2, 5, 6, 8])
    nan_b4 = b4.copy()
    nan_b4[0] = np.nan
    assert M.approach_coverage(paths, LO, HI, extra_points=nan_b4) == pytest.approx(0.5)
    cp = np.full((2, 3), np.nan)
    cur = M.coverage_curves([3, 7], paths, cp, [0, 4, 8], LO, HI, extra_points=b4)
    np.testing.assert_allclose(cur["ac"], [0.0, 0.4, 0.6])
    flat, off = M.as_flat_paths(paths)
    rep = {"rollout_index": np.array([3, 7]), "ee_path": flat, "ee_path_offsets": off, "contact_point": cp, "b4": b4}
    np.testing.assert_allclose(M.repertoire_curves(rep, [8], LO, HI)["ac"], [0.5])
    np.testing.assert_allclose(M.repertoire_curves(rep, [8], LO, HI, ac_points="path+b4")["ac"], [0.6])
    with pytest.raises(E2RError, match="ac_points"):
        M.repertoire_curves(rep, [8], LO, HI, ac_points="whole")
    with pytest.raises(E2RError, match="extra_points"):
        M.approach_coverage(paths, LO, HI, extra_points=b4[:1])


def test_coverage_curves_scale_to_many_paths():
    import time

    rng = np.random.default_rng(5)
    n, length = 20000, 30
    flat = rng.uniform(0.0, 0.8, size=(n * length, 3)).astype(np.float32)
    off = np.arange(n + 1) * length
    ridx = rng.permutation(10 * n)[:n]
    t0 = time.perf_counter()
    cur = M.coverage_curves(ridx, flat, rng.uniform(-0.05, 0.05, (n, 3)), np.linspace(0, 10 * n, 200).astype(int),
                            np.zeros(3), np.full(3, 0.8), offsets=off)
    assert time.perf_counter() - t0 < 10.0
    assert cur["ac"][-1] == pytest.approx(1.0)


def test_coverage_curves_reject_mismatched_rows():
    with pytest.raises(E2RError, match="one row per success"):
        M.coverage_curves(np.arange(3), [line(0, 0.1)] * 2, np.zeros((3, 3)), [1], LO, HI)


# ---------------------------------------------------------------------------------------------- statistics


@pytest.mark.parametrize("k, n, lo, hi", [(0, 5, 0.0, 0.43449), (5, 5, 0.56551, 1.0), (3, 10, 0.10779, 0.60322),
                                          (50, 100, 0.40383, 0.59617)])
def test_wilson_interval_known_values(k, n, lo, hi):
    a, b = M.wilson_interval(k, n)
    assert a == pytest.approx(lo, abs=1e-5) and b == pytest.approx(hi, abs=1e-5)


@pytest.mark.parametrize("k, n, lo, hi", [(81, 263, 0.2553, 0.3662), (15, 148, 0.0624, 0.1605),
                                          (0, 20, 0.0, 0.1611), (1, 29, 0.0061, 0.1718)])
def test_wilson_interval_matches_newcombe_1998(k, n, lo, hi):
    """Newcombe (1998), Statistics in Medicine 17:857-872, Table I, method 3 (score interval
    without continuity correction), printed to 4 decimals."""
    a, b = M.wilson_interval(k, n)
    assert round(a, 4) == lo and round(b, 4) == hi


def test_wilson_interval_bad_input():
    with pytest.raises(E2RError):
        M.wilson_interval(6, 5)
    with pytest.raises(E2RError):
        M.wilson_interval(0, 0)
    lo99, hi99 = M.wilson_interval(3, 10, 0.99)
    assert lo99 < 0.10779 and hi99 > 0.60322


def test_mean_ci_student_t():
    m, lo, hi = M.mean_ci([1.0, 2.0, 3.0])
    h = 4.302652729911275 / math.sqrt(3)  # t(0.975, 2) * s / sqrt(n), s = 1
    assert (m, lo, hi) == pytest.approx((2.0, 2.0 - h, 2.0 + h))
    # n >= 2 equal values: s = 0, so the t-interval m +- t * s / sqrt(n) is zero-width (documented)
    assert M.mean_ci([4.0, 4.0]) == (4.0, 4.0, 4.0)
    assert M.mean_ci([0.0] * 5, 0.99) == (0.0, 0.0, 0.0)
    # n == 1: no sample std, no interval: NaN bounds, not a zero-width interval at the value
    m, lo, hi = M.mean_ci([7.0])
    assert m == 7.0 and math.isnan(lo) and math.isnan(hi)
    with pytest.raises(E2RError):
        M.mean_ci([])


def test_holm_known_answers():
    # sorted 0.01, 0.03, 0.04: 3 x 0.01 = 0.03; 2 x 0.03 = 0.06; max(0.06, 1 x 0.04) = 0.06
    np.testing.assert_allclose(M.holm([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06], rtol=1e-12)
    # sorted 0.001, 0.02, 0.5, 0.6: 0.004; 0.06; min(1, 2 x 0.5) = 1; max(1, 0.6) = 1 (step-down)
    np.testing.assert_allclose(M.holm([0.5, 0.001, 0.02, 0.6]), [1.0, 0.004, 0.06, 1.0], rtol=1e-12)
    np.testing.assert_allclose(M.holm([0.02, 0.02]), [0.04, 0.04], rtol=1e-12)  # ties
    assert M.holm([0.3]).tolist() == [0.3] and M.holm([]).shape == (0,)
    with pytest.raises(E2RError, match="p-values in"):
        M.holm([0.1, float("nan")])
    with pytest.raises(E2RError, match="p-values in"):
        M.holm([1.2])


def test_mann_whitney_known_answers_with_ties():
    # 5 successful runs against 0 of 5: the one most extreme of C(10, 5) = 252 assignments, two-sided
    assert M.mann_whitney([1] * 5, [0] * 5) == pytest.approx(2 / 252)
    assert round(M.mann_whitney([1] * 5, [0] * 5), 4) == 0.0079
    assert M.mann_whitney([0] * 5, [1] * 5) == pytest.approx(2 / 252)
    # 1 of 5 against 0 of 5: the lone 1 is in the first sample in half the assignments -> 2 * 0.5
    assert M.mann_whitney([1, 0, 0, 0, 0], [0] * 5) == 1.0
    # 3 of 5 against 0 of 5: P(all three 1s land in sample a) = C(5, 3) / C(10, 3) = 10 / 120
    assert M.mann_whitney([1, 1, 1, 0, 0], [0] * 5) == pytest.approx(2 * 10 / 120)
    # no ties, 3 vs 3 fully separated: 2 / C(6, 3)
    assert M.mann_whitney([4, 5, 6], [1, 2, 3]) == pytest.approx(0.1)
    assert M.mann_whitney([1, 1, 1], [1, 1]) == 1.0
    assert M.mann_whitney([1, 2, 3, 4], [1, 2, 3, 4]) == 1.0
    assert M.mann_whitney(range(10), range(10, 20)) == pytest.approx(2 / math.comb(20, 10))
    with pytest.raises(E2RError):
        M.mann_whitney([], [1])
    with pytest.raises(E2RError, match="NaN"):
        M.mann_whitney([1.0, math.nan], [1.0])


def test_mann_whitney_equals_scipy_permutation_test_and_brute_force():
    """The exact p equals scipy.stats.permutation_test over every permutation and a brute-force
    enumeration of all C(n1 + n2, n1) splits, on tied samples (independent implementations)."""
    import itertools

    from scipy.stats import mannwhitneyu, permutation_test

    rng = np.random.default_rng(7)
    for n1, n2, levels in ((5, 5, 2), (4, 6, 3), (6, 3, 4), (5, 7, 10)):
        a, b = rng.integers(0, levels, n1).astype(float), rng.integers(0, levels, n2).astype(float)
        if np.all(np.concatenate([a, b]) == a[0]):
            continue
        res = permutation_test((a, b), lambda x, y: mannwhitneyu(x, y, method="asymptotic").statistic,
                               permutation_type="independent", n_resamples=np.inf, alternative="two-sided")
        pooled = np.concatenate([a, b])
        u = [mannwhitneyu(pooled[list(idx)], np.delete(pooled, list(idx)), method="asymptotic").statistic
             for idx in itertools.combinations(range(n1 + n2), n1)]
        u_obs = mannwhitneyu(a, b, method="asymptotic").statistic
        brute = min(1.0, 2 * min(np.mean(np.array(u) >= u_obs - 1e-9), np.mean(np.array(u) <= u_obs + 1e-9)))
        p = M.mann_whitney(a, b)
        assert p == pytest.approx(res.pvalue, rel=1e-12) and p == pytest.approx(brute, rel=1e-12)


def test_mann_whitney_large_samples_fall_back_to_the_normal_approximation():
    from scipy.stats import mannwhitneyu

    a, b = np.arange(60) % 7, np.arange(60) % 5
    assert M.mann_whitney(a, b) == mannwhitneyu(a, b, method="asymptotic").pvalue


def test_coverage_tracker_accumulates_like_the_batch_metrics():
    rng = np.random.default_rng(3)
    lo, hi = np.zeros(3), np.full(3, 0.4)
    paths = rng.uniform(-0.05, 0.45, (6, 20, 3))
    paths[:, 12:] = np.nan  # NaN after touch, as Outcomes.ee_path
    cps = rng.uniform(0, 0.05, (6, 3))
    cps[4] = np.nan
    surface = rng.uniform(0, 0.05, (5000, 3))
    tr = M.CoverageTracker(lo, hi, surface_points=surface)
    assert tr.ac == 0.0 and tr.gc == 0 and tr.gc_fraction == 0.0
    tr.add(paths[:2], cps[:2])
    tr.add(paths[2:], cps[2:])
    assert tr.ac == pytest.approx(M.approach_coverage(paths, lo, hi))
    gc = M.grasp_coverage(cps, surface_points=surface)
    assert tr.gc == gc["count"] and tr.gc_fraction == pytest.approx(gc["fraction"])
    assert M.CoverageTracker(lo, hi).gc_fraction is None
