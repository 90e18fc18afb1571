"""``e2r robustness`` on two scripted kuka_claw + pb_mug grasps, one robust and one fragile (real PyBullet)."""

import json
import shutil

import numpy as np
import pytest

from e2r.core.archive import SuccessArchive
from e2r.runs.repertoire import load_repertoire, save_repertoire
from e2r.analysis.robustness import robustness

from pathlib import Path

FIXTURES = Path(__file__).parents[1] / "fixtures"

pytestmark = pytest.mark.sim

ROBUST, FRAGILE = 0, 1  # rows of the test repertoire


@pytest.fixture(scope="module")
def grasps(claw_task, claw_genomes):
    """A top-down grasp of kuka_claw_pb_mug.npz (5/5 under osdr) and a wedge grasp of
    kuka_claw_grasps.npz (measured 0.3 under osdr and 0.0 under mdr, 10 trials each)."""
    with np.load(FIXTURES / "kuka_claw_grasps.npz") as z:
        wedge = z["pb_mug_success"][2]
    g = np.vstack([claw_genomes["success"][1], wedge])
    out = claw_task.evaluate(g)
    assert out.success.all()
    return g, out


def _run_dir(d, task, grasps, **run):
    """A run directory holding the successes ``grasps`` = (genomes, outcomes) of ``task``; ``run``:
    more of config.json's run entries (e.g. ``sim="mujoco"``)."""
    g, out = grasps
    d.mkdir(parents=True)
    archive = SuccessArchive(g.shape[1])
    archive.add(g, out, np.arange(len(g)), np.zeros(len(g), np.int64))
    meta = {"robot": task.robot.name, "object": task.object.name, "algo": "e2r", "seed": 0, **run}
    (d / "config.json").write_text(json.dumps({"run": meta}))
    save_repertoire(d, archive, meta=meta)
    return d


def test_robust_scores_high_fragile_scores_low(tmp_path, claw_task, grasps):
    d = _run_dir(tmp_path / "run", claw_task, grasps)
    res = robustness(d, "osdr,mdr,shake,open", "osdr=5,mdr=5", seed=0)
    assert res["trials_run_now"] == 2 * 12 and res["trials_pending"] == 0
    rb = load_repertoire(d).robustness
    assert rb.meta["trials"] == {"osdr": 5, "mdr": 5, "shake": 1, "open": 1}
    osdr, mdr = rb.score("osdr"), rb.score("mdr")
    assert osdr[ROBUST] >= 0.8 and mdr[ROBUST] >= 0.8
    assert mdr[FRAGILE] <= 0.4 and osdr[FRAGILE] < osdr[ROBUST]
    assert rb["shake_score"][ROBUST] == 1.0  # still held after the shake and the pulls
    assert rb["open_score"][ROBUST] == 1.0  # a squeeze grasp: the mug falls when the claw opens
    for c in ("osdr", "mdr"):  # Wilson intervals around the fractions
        k, n, lo, hi = rb[f"{c}_k"], rb[f"{c}_n"], rb[f"{c}_lo"], rb[f"{c}_hi"]
        assert (n == 5).all() and np.all(lo <= k / n) and np.all(k / n <= hi)
    assert (rb["osdr_weighted"] > 0).all()  # the authors' number: successes weighted by the offset norm (m)
    # readable without e2r: plain npz + json
    with np.load(d / "robustness.npz", allow_pickle=False) as z:
        assert z["osdr_trials"].shape == (2, 5) and z["osdr_trials"].dtype == np.int8
    assert json.loads((d / "robustness.json").read_text())["format"] == "e2r.robustness/1"
    # the robust one is selected, as a run directory that replay reproduces
    from e2r.export.replay import replay
    from e2r.analysis.robustness import select

    assert select(d, 1, "best")["indices"] == [ROBUST]
    assert replay(d / "best", 0)["reproduced"]


def test_bit_identical_across_workers_and_resume(tmp_path, claw_task, grasps):
    kw = dict(criteria="mdr,shake", trials="mdr=2", seed=4)
    serial = _run_dir(tmp_path / "serial", claw_task, grasps)
    robustness(serial, **kw)
    procs = tmp_path / "procs"
    shutil.copytree(serial, procs)
    robustness(procs, executor="process", workers=2, force=True, **kw)
    dasked = tmp_path / "dask"
    shutil.copytree(serial, dasked)
    pytest.importorskip("distributed")
    robustness(dasked, executor="dask", workers=2, force=True, **kw)
    resumed = _run_dir(tmp_path / "resumed", claw_task, grasps)
    first = robustness(resumed, batch=2, max_batches=1, **kw)
    assert first["trials_run_now"] == 2 and first["trials_pending"] == 4
    part = load_repertoire(resumed).robustness
    assert (part["mdr_trials"] >= 0).sum() + (part["shake_trials"] >= 0).sum() == 2
    again = robustness(resumed, **kw)
    assert again["trials_run_now"] == 4
    ref = load_repertoire(serial).robustness
    for other in (procs, dasked, resumed):
        rb = load_repertoire(other).robustness
        assert sorted(rb.arrays) == sorted(ref.arrays)
        for key, v in ref.arrays.items():
            assert np.array_equal(v, rb.arrays[key], equal_nan=v.dtype.kind == "f"), key
    # a different seed draws other perturbations (the trial verdicts may agree, the draws do not)
    from e2r.analysis.robustness import Settings, draw

    assert draw(Settings(), claw_task.robot, 4, 0, "mdr", 0) != draw(Settings(), claw_task.robot, 5, 0, "mdr", 0)
    # mixing seeds in one file is refused
    from e2r.errors import E2RError

    with pytest.raises(E2RError, match="another seed"):
        robustness(serial, criteria="mdr", trials="mdr=2", seed=5)


def test_a_selection_draws_what_its_grasps_drew_in_their_run(tmp_path, claw_task, grasps):
    """Extending the scores of a selection (whose rows are renumbered) gives the trials the source
    run gives: draws are keyed by the grasp's row in the run that found it (``source_rows``)."""
    from e2r.analysis.robustness import select

    g, out = grasps
    src = _run_dir(tmp_path / "src", claw_task, (g[::-1], out[::-1]))  # the robust grasp in row 1
    robustness(src, criteria="osdr", trials="osdr=1", seed=2)
    sel = select(src, 1, "one", min_robustness=0.5, criterion="osdr")
    row = sel["indices"][0]
    assert row == 1  # the robust grasp, now row 0 of the selection
    picked = load_repertoire(src / "one")
    assert picked.meta["source_rows"] == [row]
    robustness(src / "one", criteria="osdr", trials="osdr=3", seed=2)  # 2 new trials on the renumbered row 0
    robustness(src, criteria="osdr", trials="osdr=3", seed=2)
    a, b = load_repertoire(src / "one").robustness, load_repertoire(src).robustness
    assert a["osdr_trials"].shape == (1, 3) and (a["osdr_trials"] >= 0).all()
    assert np.array_equal(a["osdr_trials"][0], b["osdr_trials"][row])
    # the same offsets were drawn: the authors' weighted OSDR (sum of the passed trials' offset norms) agrees
    assert a["osdr_k"][0] > 0 and a["osdr_weighted"][0] == b["osdr_weighted"][row]


def test_mujoco_scores_on_mujoco_and_says_so_for_the_arm_noise(tmp_path, capsys):
    """A MuJoCo run is scored on MuJoCo (its config's backend), the file records that physics, a
    squeeze grasp that holds under object-pose noise scores high there, and the arm-noise note is
    printed once: the criteria run, with the scores they give."""
    from e2r import make_task
    from e2r.analysis.robustness import load_robustness

    task = make_task("baxter_2f", "gelatin_box", backend="mujoco")
    with np.load(FIXTURES / "baxter_2f_grasps_mujoco.npz") as z:
        g = z["gelatin_box_success"][:1]
    out = task.evaluate(g)
    assert out.success.all()
    d = _run_dir(tmp_path / "mj", task, (g, out), sim="mujoco")
    task.close()
    capsys.readouterr()
    robustness(d, criteria="osdr,jsdr", trials="3", seed=0)
    err = capsys.readouterr().err
    assert err.count("e2r: note: jsdr adds the authors' arm-target noise") == 1 and "--sim pybullet" in err
    scores = load_robustness(d)
    assert scores.meta["physics"]["backend"] == "mujoco"
    assert (scores["osdr_trials"] >= 0).all() and scores["osdr_k"][0] == 3  # measured 12 / 12 (docs/robustness.md)
    # another backend's trials are not mixed into these: the error names what differs and the fix
    from e2r.errors import E2RError

    with pytest.raises(E2RError, match=r"another physics \(backend 'mujoco' -> 'pybullet', .*pass --sim mujoco to "
                                       r"extend them, or --force"):
        robustness(d, criteria="osdr", trials="3", seed=0, backend="pybullet")
    err = capsys.readouterr().err
    assert "was found on mujoco and is scored on pybullet" in err and "never mixed" not in err
