"""Campaign report and e2r plot on synthetic run directories (no simulator)."""

import argparse
import csv
import json
import math
import sys

import numpy as np
import pytest
from scipy.stats import t as student_t

from e2r import metrics
from e2r.analysis import report
from e2r.runs.campaign import Campaign, run_dir
from e2r.errors import E2RError
from e2r.analysis.report import Geometry

ROBOT, OBJ = "kuka_claw", "pb_mug"
BUDGET = 100
CELL, VOXEL = metrics.AC_CELL, metrics.GC_VOXEL
BOX_LO, BOX_HI = np.zeros(3), np.full(3, 0.4)  # 10 x 10 x 10 cells of 4 cm
N_CELLS = 1000
SURFACE_VOXELS = [(i, j, 0) for i in range(10) for j in range(10)]  # a 10 x 10 cm plate, 100 voxels
GEOM = {(ROBOT, OBJ): Geometry(BOX_LO, BOX_HI, (np.array(SURFACE_VOXELS) + 0.5) * VOXEL)}
Z95 = 1.959963984540054


def cell_centre(ijk, lo=BOX_LO):
    return np.asarray(lo, float) + (np.asarray(ijk, float) + 0.5) * CELL


def write_run(d, algo, seed, successes, budget=BUDGET, finished=True, logged=None, lo=BOX_LO):
    """A run directory in the documented format. ``successes``: list of (rollout index, [AC cells], contact voxel)."""
    d.mkdir(parents=True, exist_ok=True)
    n = len(successes)
    paths = []
    for _, cells, _ in successes:
        pts = [np.array([-5.0, -5.0, -5.0])]  # outside the box: ignored by AC
        for c in cells:
            centre = cell_centre(c, lo)
            pts += [centre - 0.01, centre, centre + 0.01]  # all inside that 4 cm cell
        paths.append(np.array(pts, np.float32))
    offsets = np.zeros(n + 1, np.int64)
    offsets[1:] = np.cumsum([len(p) for p in paths])
    arrays = {
        "genome": np.zeros((n, 22)), "rollout_index": np.array([s[0] for s in successes], np.int64).reshape(n),
        "generation": np.zeros(n, np.int64), "t_touch": np.full(n, 100, np.int64), "t_close": np.full(n, 120, np.int64),
        "b1": np.zeros((n, 3)), "b2": np.zeros((n, 3)), "b3": np.tile([0, 0, 0, 1.0], (n, 1)), "b4": np.zeros((n, 3)),
        "b5": np.tile([0, 0, 0, 1.0], (n, 1)),
        "contact_point": (np.array([s[2] for s in successes], float).reshape(n, 3) + 0.5) * VOXEL,
        "lift": np.full(n, 0.05), "table_contact": np.zeros(n, bool),
        "ee_path": np.concatenate(paths) if paths else np.zeros((0, 3), np.float32), "ee_path_offsets": offsets,
    }
    np.savez_compressed(d / "repertoire.npz", **arrays)
    meta = {"robot": ROBOT, "object": OBJ, "algo": algo, "seed": seed, "genome_dim": 22, "episode_steps": 500}
    (d / "repertoire.json").write_text(json.dumps({"format": "e2r.repertoire/1", "n": n, "fields": sorted(arrays),
                                                   **meta}))
    first = min((s[0] for s in successes), default=None)
    (d / "summary.json").write_text(json.dumps({
        "robot": ROBOT, "object": OBJ, "algo": algo, "seed": seed, "budget": budget, "rollouts": budget,
        "generations": 3, "successes": n, "first_success_rollout": first, "wall_s": 1.5, "finished": finished,
        "versions": {}}))
    (d / "config.json").write_text(json.dumps({"run": {"robot": ROBOT, "object": OBJ, "algo": algo, "budget": budget,
                                                       "seed": seed, "checkpoint_every": 5, "params": {}},
                                               "digest": "0" * 16, "task": {}}))
    with open(d / "metrics.jsonl", "w") as fh:
        for r in range(50, budget + 1, 50):
            rec = {"generation": r // 50 - 1, "rollouts": r, "successes": 0, "first_success_rollout": first}
            if logged is not None:
                rec.update(approach_coverage=logged.get(r), grasp_coverage=1, grasp_coverage_fraction=0.5)
            fh.write(json.dumps(rec) + "\n")


def e2r_successes(seed):
    """4 + 2 seed successes; success i visits cells (i,0,0), (i,1,0) and first touches voxel (i,0,0) (on the plate)."""
    return [(10 * i + seed + 5, [(i, 0, 0), (i, 1, 0)], (i, 0, 0)) for i in range(4 + 2 * seed)]


def random_successes(seed):
    """``seed`` successes, one new cell each, contacts off the plate (z voxel 5)."""
    return [(60 + 7 * i, [(0, 5, 5 + i)], (i, 0, 5)) for i in range(seed)]


@pytest.fixture(scope="module")
def campaign_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign")
    c = Campaign(robots=[ROBOT], objects=[OBJ], algos=["e2r", "random"], seeds=[0, 1, 2], budget=BUDGET,
                 params={"mu": 20})
    (out / "campaign.json").write_text(json.dumps(c.to_dict()))
    for s in c.seeds:
        extra = []
        budget = BUDGET
        if s == 2:  # extended to 150 rollouts: the success at rollout 130 must not count
            extra, budget = [(130, [(9, 9, 9)], (5, 5, 5))], 150
        write_run(run_dir(out, ROBOT, OBJ, "e2r", s), "e2r", s, e2r_successes(s) + extra, budget=budget,
                  logged={50: 0.5, 100: 0.123, 150: 0.999})
        write_run(run_dir(out, ROBOT, OBJ, "random", s), "random", s, random_successes(s))
    files = report.write_report(out, geometry=GEOM)
    doc = json.loads((out / "report.json").read_text())
    return out, c, files, doc


def cell(doc, algo):
    (hit,) = [x for x in doc["cells"] if x["algo"] == algo]
    return hit


def runs_of(doc, algo):
    return sorted((r for r in doc["runs"] if r["algo"] == algo), key=lambda r: r["seed"])


def test_files_written(campaign_dir):
    out, _, files, _ = campaign_dir
    names = {p.name for p in files}
    assert {"report.md", "report.json", "runs.csv", f"fig1_paths_{ROBOT}_{OBJ}.png", f"fig3_success_{ROBOT}.png",
            f"fig4_coverage_{ROBOT}_{OBJ}.png"} <= names
    for p in files:
        assert p.exists() and p.stat().st_size > 0
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    md = (out / "report.md").read_text()
    for p in files:
        if p.suffix == ".png":
            assert f"]({p.name})" in md
    assert "Budget 100 rollouts per run" in md and "`mu=20`" in md and "How to read" in md
    assert "Missing runs" not in md
    # every E2R seed beats every random seed: p and min. p print as the same number
    # raw p / Holm p over the report's 3 tests (3 x 0.1), not bold: adjusted p >= 0.05
    assert "| 0.1 / 0.3 (E2R higher) | 0.1 / 0.3 (E2R higher) | 0.1 / 0.3 (E2R higher) | 3 / 3 | 0.1 |" in md
    assert "Holm-Bonferroni adjusted value over the family of all 3 E2R-vs-baseline tests of this report" in md
    assert "failed, unfinished and missing runs are left out, not counted as 0" in md
    assert "2 / C(n1 + n2, n1) is the smallest raw p" in md


def test_per_run_numbers(campaign_dir):
    _, _, _, doc = campaign_dir
    e, r = runs_of(doc, "e2r"), runs_of(doc, "random")
    assert all(x["status"] == "ok" for x in e + r)
    assert [x["repertoire_size"] for x in e] == [4, 6, 8]
    assert [x["repertoire_size"] for x in r] == [0, 1, 2]
    assert [x["success"] for x in r] == [False, True, True]
    assert e[2]["excluded_after_budget"] == 1 and e[0]["excluded_after_budget"] == 0
    assert [x["ac"] for x in e] == pytest.approx([2 * n / N_CELLS for n in (4, 6, 8)])
    assert [x["ac"] for x in r] == pytest.approx([n / N_CELLS for n in (0, 1, 2)])
    assert [x["gc"] for x in e] == [4, 6, 8] and [x["gc"] for x in r] == [0, 1, 2]
    assert [x["gc_fraction"] for x in e] == pytest.approx([n / len(SURFACE_VOXELS) for n in (4, 6, 8)])
    # random's contacts float 5 cm above the plate: the fraction snaps them to the nearest surface voxel
    assert [x["gc_fraction"] for x in r] == pytest.approx([0.0, 0.01, 0.02])
    assert [x["gc_off_surface"] for x in e] == [0, 0, 0] and [x["gc_off_surface"] for x in r] == [0, 1, 2]
    assert e[0]["n_surface_voxels"] == len(SURFACE_VOXELS)
    assert [x["first_success_rollouts"] for x in e] == [6, 7, 8]  # index seed + 5, as a count
    assert [x["first_success_rollouts"] for x in r] == [None, 61, 61]
    assert e[2]["logged_ac"] == 0.123  # the last metrics.jsonl record within the budget
    assert r[0]["logged_ac"] is None  # an older run without coverage keys
    curve = e[2]["curve"]
    assert curve["rollouts"][0] == 0 and curve["rollouts"][-1] == BUDGET
    assert curve["successes"][-1] == 8 and curve["gc"][-1] == 8 and curve["ac"][-1] == pytest.approx(16 / N_CELLS)


def test_aggregates(campaign_dir):
    _, _, _, doc = campaign_dir
    e, r = cell(doc, "e2r"), cell(doc, "random")
    assert e["run_success"]["k"] == 3 and e["run_success"]["n"] == 3 and e["run_success"]["hi"] == 1.0
    k, n = 2, 3
    p = k / n
    centre = (p + Z95**2 / (2 * n)) / (1 + Z95**2 / n)
    half = Z95 * math.sqrt(p * (1 - p) / n + Z95**2 / (4 * n * n)) / (1 + Z95**2 / n)
    rs = r["run_success"]
    assert (rs["k"], rs["n"]) == (2, 3) and rs["rate"] == pytest.approx(p)
    assert rs["lo"] == pytest.approx(centre - half) and rs["hi"] == pytest.approx(centre + half)
    sizes = np.array([4.0, 6.0, 8.0])
    h = student_t.ppf(0.975, 2) * sizes.std(ddof=1) / math.sqrt(3)
    assert e["repertoire_size"]["mean"] == pytest.approx(6.0)
    assert e["repertoire_size"]["lo"] == pytest.approx(6.0 - h) and e["repertoire_size"]["hi"] == pytest.approx(6.0 + h)
    assert e["ac"]["mean"] == pytest.approx(12 / N_CELLS) and e["gc"]["mean"] == pytest.approx(6.0)
    assert e["gc_fraction"]["mean"] == pytest.approx(0.06)
    assert e["first_success_rollouts"] == {"median": 7.0, "n_found": 3, "n": 3}
    assert r["first_success_rollouts"] == {"median": 61.0, "n_found": 2, "n": 3}
    assert e["n_missing"] == 0


def test_significance(campaign_dir):
    _, _, _, doc = campaign_dir
    (row,) = doc["tests"]
    assert row["baseline"] == "random" and row["n_e2r"] == 3 and row["n_baseline"] == 3
    for key in ("repertoire_size", "ac", "gc"):
        # every E2R seed beats every random seed: the smallest two-sided exact p for 3 vs 3, 2 / C(6, 3)
        assert row[key]["higher"] == "e2r"
        assert row[key]["p"] == pytest.approx(0.1)
        # Holm over the family of 3 equal p-values: 3 x 0.1, then max(0.3, 2 x 0.1), max(0.3, 0.1)
        assert row[key]["p_holm"] == pytest.approx(0.3)
    assert doc["multiple_comparisons"]["m"] == 3 and doc["multiple_comparisons"]["method"] == "holm-bonferroni"
    assert row["min_p"] == pytest.approx(0.1)
    assert all(row[key]["p"] >= row["min_p"] - 1e-12 for key in ("repertoire_size", "ac", "gc"))
    assert report.min_p_value(5, 5) == pytest.approx(0.0079, abs=5e-5)
    from e2r.metrics import mann_whitney

    assert mann_whitney([1] * 5, [0] * 5) == pytest.approx(report.min_p_value(5, 5))  # the sentence holds
    assert mann_whitney([2, 2, 3], [1, 1, 1, 1]) == pytest.approx(report.min_p_value(3, 4))
    c = Campaign(robots=[ROBOT], objects=[OBJ], algos=["random"], seeds=[0], budget=BUDGET)
    assert report.significance(doc["runs"], c) == []


def test_holm_family_is_every_test_of_the_report():
    """Two objects, one baseline, three metrics: object A's E2R runs [4, 6, 8] all above the
    baseline's [0, 1, 2] (p = 2 / C(6, 3) = 0.1 on each metric), object B's all equal (p = 1), and
    B's baseline has no GC value: that test is not in the family, m = 5. Holm: sorted 0.1, 0.1,
    0.1, 1, 1 -> 5 x 0.1 = 0.5, max(0.5, 0.4), max(0.5, 0.3); then min(1, 2 x 1), 1. A per-object
    family would give 0.3 for A."""
    c = Campaign(robots=[ROBOT], objects=["A", "B"], algos=["e2r", "random"], seeds=[0, 1, 2], budget=BUDGET)
    runs = []
    for seed, (hi, lo) in enumerate(((4, 0), (6, 1), (8, 2))):
        for algo, v in (("e2r", hi), ("random", lo)):
            runs.append({"status": "ok", "robot": ROBOT, "object": "A", "algo": algo, "seed": seed,
                         "repertoire_size": v, "ac": v / 10, "gc": v})
        for algo in ("e2r", "random"):
            runs.append({"status": "ok", "robot": ROBOT, "object": "B", "algo": algo, "seed": seed,
                         "repertoire_size": 1, "ac": 0.1, "gc": None if algo == "random" else 1})
    runs.append({"status": "missing", "robot": ROBOT, "object": "A", "algo": "random", "seed": 3})
    a, b = report.significance(runs, c)
    assert report.family_size([a, b]) == 5 and b["gc"] is None
    for key in report.TEST_KEYS:
        assert a[key]["p"] == pytest.approx(0.1) and a[key]["p_holm"] == pytest.approx(0.5)
    for key in ("repertoire_size", "ac"):
        assert b[key]["p"] == 1.0 and b[key]["p_holm"] == 1.0
    assert report._p_text(a["ac"]) == "0.1 / 0.5 (E2R higher)"
    assert report._p_text({"p": 0.01, "p_holm": 0.03, "higher": "baseline"}) == "**0.01 / 0.03** (baseline higher)"
    assert report._p_text({"p": 0.01, "p_holm": 0.06, "higher": "e2r"}) == "0.01 / 0.06 (E2R higher)"  # bold: adjusted


def test_failed_runs_are_left_out_not_counted_as_zero(tmp_path):
    """E2R seeds 0 and 1 finished with 2 and 4 grasps, seed 2 failed (failed.json) after finding
    some: the cell is the mean of 2 and 4 over n = 2, not (2 + 4 + 0) / 3; random seed 0 finished
    without a grasp and counts, with 0."""
    out = tmp_path / "c"
    out.mkdir()
    c = Campaign(robots=[ROBOT], objects=[OBJ], algos=["e2r", "random"], seeds=[0, 1, 2], budget=BUDGET)
    (out / "campaign.json").write_text(json.dumps(c.to_dict()))
    for seed, n in ((0, 2), (1, 4), (2, 8)):
        write_run(run_dir(out, ROBOT, OBJ, "e2r", seed), "e2r", seed, e2r_successes(2)[:n])
        write_run(run_dir(out, ROBOT, OBJ, "random", seed), "random", seed, random_successes(seed))
    (run_dir(out, ROBOT, OBJ, "e2r", 2) / "failed.json").write_text(json.dumps({"exit": 1, "reason": "boom"}))
    report.write_report(out, geometry=GEOM, figures=False)
    doc = json.loads((out / "report.json").read_text())
    e, r = cell(doc, "e2r"), cell(doc, "random")
    assert e["repertoire_size"]["n"] == 2 and e["repertoire_size"]["mean"] == pytest.approx(3.0)
    assert e["n_missing"] == 1 and e["missing_seeds"] == [2]
    assert r["repertoire_size"]["n"] == 3 and r["repertoire_size"]["mean"] == pytest.approx(1.0)  # 0, 1, 2
    (t,) = doc["tests"]
    assert (t["n_e2r"], t["n_baseline"]) == (2, 3)
    md = (out / "report.md").read_text()
    assert "failed, unfinished and missing runs are left out, not counted as 0" in md and "boom" in md


def test_runs_csv(campaign_dir):
    out, _, _, _ = campaign_dir
    rows = list(csv.DictReader(open(out / "runs.csv")))
    assert len(rows) == 6 and set(rows[0]) == set(report.CSV_COLUMNS)
    row = [x for x in rows if x["algo"] == "random" and x["seed"] == "0"][0]
    assert row["status"] == "ok" and row["repertoire_size"] == "0" and row["first_success_rollouts"] == ""


def test_missing_runs_and_task_geometry(tmp_path):
    out = tmp_path / "c"
    c = Campaign(robots=[ROBOT], objects=[OBJ], algos=["e2r", "random"], seeds=[0, 1], budget=BUDGET)
    (out).mkdir()
    (out / "campaign.json").write_text(json.dumps(c.to_dict()))
    geom = report.task_geometry(ROBOT, OBJ)  # the real op-space box and mug surface
    from e2r.physics.task import make_task

    lo, hi = make_task(ROBOT, OBJ).robot.scene.op_space()
    np.testing.assert_allclose(geom.box_lo, lo)
    np.testing.assert_allclose(geom.box_hi, hi)
    assert geom.surface_points is not None and len(geom.surface_points) > 100
    write_run(run_dir(out, ROBOT, OBJ, "e2r", 0), "e2r", 0, [(3, [(1, 2, 3), (4, 5, 6)], (0, 0, 0))], lo=lo)
    write_run(run_dir(out, ROBOT, OBJ, "random", 0), "random", 0, [])
    write_run(run_dir(out, ROBOT, OBJ, "random", 1), "random", 1, [], finished=False)  # unfinished; e2r s1 absent
    files = report.write_report(out, figures=False)
    assert [p.name for p in files] == ["report.md", "report.json", "runs.csv", "figure_data.npz"]
    doc = json.loads((out / "report.json").read_text())
    status = {(r["algo"], r["seed"]): r["status"] for r in doc["runs"]}
    assert status == {("e2r", 0): "ok", ("e2r", 1): "missing", ("random", 0): "ok", ("random", 1): "missing"}
    (e,) = [r for r in doc["runs"] if r["algo"] == "e2r" and r["seed"] == 0]
    assert e["ac"] == pytest.approx(2 / metrics.n_cells(lo, hi))
    assert cell(doc, "e2r")["n_runs"] == 1 and cell(doc, "e2r")["missing_seeds"] == [1]
    assert cell(doc, "e2r")["repertoire_size"]["lo"] is None  # one seed: no interval
    md = (out / "report.md").read_text()
    assert "## Missing runs" in md
    assert "`runs/kuka_claw/pb_mug/e2r/s1`: not run yet" in md
    assert "`runs/kuka_claw/pb_mug/random/s1`: unfinished" in md
    rows = list(csv.DictReader(open(out / "runs.csv")))
    assert sorted(r["status"] for r in rows) == ["missing", "missing", "ok", "ok"]


def test_without_matplotlib(tmp_path, monkeypatch):
    out = tmp_path / "c"
    c = Campaign(robots=[ROBOT], objects=[OBJ], algos=["random"], seeds=[0], budget=BUDGET)
    out.mkdir()
    (out / "campaign.json").write_text(json.dumps(c.to_dict()))
    write_run(run_dir(out, ROBOT, OBJ, "random", 0), "random", 0, random_successes(1))
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    files = report.write_report(out, geometry=GEOM)
    assert [p.name for p in files] == ["report.md", "report.json", "runs.csv", "figure_data.npz"]
    assert "matplotlib is not installed" in (out / "report.md").read_text()
    with pytest.raises(E2RError, match="matplotlib"):
        report.plot(out, geometry=GEOM)


def test_pooled_paths_sample_size():
    rng = np.random.default_rng(0)
    parts = [(300, [np.zeros((2, 3))] * 250), (10, [np.ones((2, 3))] * 10), (0, [])]
    assert len(report._pooled_paths(parts, rng)) == 250
    assert len(report._pooled_paths([(3, [np.zeros((1, 3))] * 3)], rng)) == 3
    assert report._pooled_paths([(0, [])], rng) == []


def test_plot_single_run_and_cli(campaign_dir, capsys):
    pytest.importorskip("matplotlib")
    out, _, _, _ = campaign_dir
    d = run_dir(out, ROBOT, OBJ, "e2r", 0)
    parser = argparse.ArgumentParser(prog="e2r")
    report.add_plot_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["plot", str(d)])  # default geometry: make_task(kuka_claw, pb_mug)
    assert args.func(args) == 0
    printed = json.loads(capsys.readouterr().out.strip())
    assert sorted(printed["plots"]) == sorted(str(d / n) for n in ("fig1_paths.png", "fig4_coverage.png"))
    for name in ("fig1_paths.png", "fig4_coverage.png"):
        assert (d / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_campaign_dir(campaign_dir):
    pytest.importorskip("matplotlib")
    out, _, _, _ = campaign_dir
    files = report.plot(out, geometry=GEOM)
    assert sorted(p.name for p in files) == sorted([f"fig1_paths_{ROBOT}_{OBJ}.png", f"fig3_success_{ROBOT}.png",
                                                    f"fig4_coverage_{ROBOT}_{OBJ}.png"])


def test_plot_bad_dir(tmp_path):
    with pytest.raises(E2RError, match="neither a campaign directory"):
        report.plot(tmp_path)
    with pytest.raises(E2RError, match="does not exist"):
        report.plot(tmp_path / "nope")


def _write_scores(d, scores, criterion="mdr", trials=10, opened=None):
    """A robustness file for the run in ``d``: success ``i`` passes ``scores[i] * trials`` of its trials;
    ``opened``: the ``open`` verdict of each success (1 squeeze, 0 hook or support, -1 not run)."""
    from e2r.analysis.robustness import _save

    k = np.round(np.asarray(scores, float) * trials).astype(int)
    m = np.array([[1] * ki + [0] * (trials - ki) for ki in k], np.int8).reshape(len(k), trials)
    crit, n = {criterion: m}, {criterion: trials}
    if opened is not None:
        crit["open"], n["open"] = np.asarray(opened, np.int8).reshape(-1, 1), 1
    _save(d, np.arange(len(k)), crit, {"format": "e2r.robustness/1", "trials": n}, {})


def test_robustness_in_report(tmp_path):
    c = Campaign(robots=[ROBOT], objects=[OBJ], algos=["e2r", "random"], seeds=[0, 1], budget=BUDGET)
    (tmp_path / "campaign.json").write_text(json.dumps(c.to_dict()))
    scores = {("e2r", 0): [1.0, 0.9, 0.8, 0.1], ("e2r", 1): [0.5, 0.8, 0.8, 0.9, 1.0, 0.0], ("random", 1): [0.3]}
    for algo, succ in (("e2r", e2r_successes), ("random", random_successes)):
        for s in c.seeds:
            d = run_dir(tmp_path, ROBOT, OBJ, algo, s)
            write_run(d, algo, s, succ(s))
            if (algo, s) in scores:
                _write_scores(d, scores[(algo, s)], opened=[1, 0, 1, -1] if (algo, s) == ("e2r", 0) else None)
    files = report.write_report(tmp_path, geometry=GEOM)
    assert f"fig5_robustness_{ROBOT}.png" in {p.name for p in files}
    doc = json.loads((tmp_path / "report.json").read_text())
    r0, r1 = runs_of(doc, "e2r")
    assert (r0["robust_criterion"], r0["robust_scored"], r0["robust_count"]) == ("mdr", 4, 3)
    assert r0["robust_share"] == 0.75 and r0["robust_mean"] == pytest.approx(0.7)
    assert r0["robust_diverse"] == 3  # e2r success i first touches voxel (i, 0, 0): 3 robust ones, 3 voxels
    assert r1["robust_share"] == pytest.approx(4 / 6)
    assert (r0["squeeze_scored"], r0["squeeze_share"]) == (3, pytest.approx(2 / 3))  # the -1 was not run
    assert r1["squeeze_scored"] is None
    rb = cell(doc, "e2r")["robustness"]
    assert rb["squeeze_grasps"] == 3 and rb["squeeze"]["mean"] == pytest.approx(2 / 3)
    assert rb["n_runs"] == 2 and rb["grasps"] == 10 and rb["share"]["mean"] == pytest.approx((0.75 + 4 / 6) / 2)
    assert cell(doc, "random")["robustness"]["share"]["mean"] == 0.0  # its seed 0 has no success, no scores
    md = (tmp_path / "report.md").read_text()
    assert "### Robustness (e2r robustness)" in md and f"](fig5_robustness_{ROBOT}.png)" in md
    assert "| pb_mug | E2R | mdr | 2 | 10 |" in md and "| 66.7 of 3 |" in md
    rows = list(csv.DictReader(open(tmp_path / "runs.csv")))
    assert {r["robust_count"] for r in rows if r["algo"] == "e2r"} == {"3", "4"}


def test_a_report_folder_without_its_runs_redraws_the_same_figures(tmp_path):
    """report.json + figure_data.npz are enough to redraw Figs. 1, 3, 4 and 5 (a committed report)."""
    import shutil

    c = Campaign(robots=[ROBOT], objects=[OBJ], algos=["e2r", "random"], seeds=[0, 1], budget=BUDGET)
    camp = tmp_path / "campaign"
    camp.mkdir()
    (camp / "campaign.json").write_text(json.dumps(c.to_dict()))
    for algo, succ in (("e2r", e2r_successes), ("random", random_successes)):
        for s in c.seeds:
            d = run_dir(camp, ROBOT, OBJ, algo, s)
            write_run(d, algo, s, succ(s))
            if algo == "e2r":
                _write_scores(d, [0.9] * len(succ(s)))
    files = report.write_report(camp, geometry=GEOM)
    figs = sorted(p.name for p in files if p.suffix == ".png")
    assert f"fig5_robustness_{ROBOT}.png" in figs and f"fig1_paths_{ROBOT}_{OBJ}.png" in figs
    kept = tmp_path / "committed"
    kept.mkdir()
    for name in ("report.json", report.FIGURE_DATA):
        shutil.copy(camp / name, kept / name)
    redrawn = report.plot(kept, geometry=GEOM)
    assert sorted(p.name for p in redrawn) == figs
    for name in figs:
        assert (kept / name).read_bytes() == (camp / name).read_bytes(), name
    (kept / report.FIGURE_DATA).write_bytes(b"not a zip")
    with pytest.raises(E2RError, match="the report in .* is corrupt"):
        report.plot(kept, geometry=GEOM)
