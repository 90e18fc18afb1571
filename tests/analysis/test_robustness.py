"""Robustness files, parsing, bad input and ``e2r select`` on synthetic repertoires (no simulator)."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from e2r.cli import main
from e2r.errors import E2RError
from e2r.runs.repertoire import FORMAT, load_repertoire
from e2r.analysis.robustness import (DEFAULT_TRIALS, Settings, _save, arm_noise_note, draw, farthest_point_sampling,
                            parse_criteria, parse_trials, select)



def write_rep(d, b2, scores=None, criterion="mdr"):
    """A run directory with ``len(b2)`` successes at end-effector positions ``b2`` (n, 3), and, when
    given, a robustness file with those ``criterion`` scores (out of 10 trials)."""
    d.mkdir(parents=True, exist_ok=True)
    b2 = np.asarray(b2, float)
    n = len(b2)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    arrays = {"genome": np.zeros((n, 4)), "rollout_index": np.arange(n), "generation": np.zeros(n, np.int64),
              "t_touch": np.full(n, 10), "t_close": np.full(n, 12), "b1": np.zeros((n, 3)), "b2": b2, "b3": q,
              "b4": b2 + 0.1, "b5": q, "contact_point": b2 / 10.0, "lift": np.full(n, 0.1),
              "table_contact": np.zeros(n, bool), "ee_path": np.repeat(b2, 2, axis=0).astype(np.float32),
              "ee_path_offsets": np.arange(0, 2 * n + 1, 2)}
    np.savez(d / "repertoire.npz", **arrays)
    meta = {"robot": "kuka_claw", "object": "pb_mug", "algo": "e2r", "seed": 0}
    (d / "repertoire.json").write_text(json.dumps({"format": FORMAT, "n": n, "fields": sorted(arrays), **meta}))
    (d / "config.json").write_text(json.dumps({"run": meta}))
    (d / "summary.json").write_text(json.dumps({**meta, "budget": n, "rollouts": n, "successes": n, "finished": True}))
    if scores is not None:
        k = np.round(np.asarray(scores) * 10).astype(int)
        m = np.array([[1] * ki + [0] * (10 - ki) for ki in k], np.int8)
        _save(d, np.arange(n), {criterion: m}, {"format": "e2r.robustness/1", "robot": "kuka_claw", "object": "pb_mug",
                                               "seed": 0, "sample": None, "trials": {criterion: 10}}, {})
    return d


def test_parse():
    assert parse_criteria(None) == ["osdr", "jsdr", "fdr", "mdr", "shake", "open"]
    assert parse_criteria("MDR, osdr,mdr") == ["mdr", "osdr"]
    assert parse_trials(None, ["osdr", "mdr"]) == {"osdr": 200, "mdr": 100}
    assert DEFAULT_TRIALS == {"osdr": 200, "jsdr": 200, "fdr": 50, "mdr": 100, "shake": 1, "open": 1}
    assert parse_trials("7", ["osdr", "fdr"]) == {"osdr": 7, "fdr": 7}
    assert parse_trials("fdr=3", ["osdr", "fdr"]) == {"osdr": 200, "fdr": 3}
    with pytest.raises(E2RError, match="unknown criterion"):
        parse_criteria("osdr,wobble")
    with pytest.raises(E2RError, match=">= 1"):
        parse_trials("0", ["osdr"])
    with pytest.raises(E2RError, match="not among --criteria"):
        parse_trials("mdr=3", ["osdr"])


def test_draws_are_per_trial_and_as_the_authors():
    robot = SimpleNamespace(arm_lower=(-1.0, -2.0), arm_upper=(1.0, 2.0))  # what draw reads of a RobotSpec
    s = Settings()
    a = draw(s, robot, 0, 3, "mdr", 7)
    assert a == draw(s, robot, 0, 3, "mdr", 7)  # (seed, grasp, criterion, trial) only
    assert a != draw(s, robot, 0, 3, "mdr", 8) and a != draw(s, robot, 0, 4, "mdr", 7)
    assert a.object_offset[2] == 0.0 and a.arm_noise == (0.002, 0.004)  # 0.002 of each joint's half range
    assert 0.01 <= a.rolling_friction <= 0.04 and 0.1 <= a.spinning_friction <= 0.4
    o = draw(s, robot, 0, 3, "osdr", 0)
    assert o.arm_noise is None and o.rolling_friction is None
    assert draw(s, robot, 0, 3, "shake", 0) is None and draw(s, robot, 0, 3, "open", 1) is not None
    xy = np.array([draw(s, robot, 0, g, "osdr", 0).object_offset[:2] for g in range(400)])
    assert 0.0045 < xy.std() < 0.0055  # sigma 5 mm


def test_the_arm_noise_note_names_the_noisy_criteria_on_mujoco_only():
    """jsdr, mdr and the perturbed shake / open trials (after trial 0) carry the arm noise."""
    note = arm_noise_note("mujoco", {"osdr": 200, "jsdr": 200, "mdr": 100, "shake": 5, "open": 1})
    assert note.startswith("e2r: note: jsdr, mdr, shake add") and "--sim pybullet" in note and "\n" not in note
    assert arm_noise_note("mujoco", {"mdr": 100}).startswith("e2r: note: mdr adds the authors' arm-target noise")
    assert arm_noise_note("pybullet", {"jsdr": 200, "mdr": 100}) is None
    assert arm_noise_note("mujoco", {"osdr": 200, "fdr": 50, "shake": 1, "open": 1}) is None


def test_bad_input_one_line(tmp_path, capsys):
    empty = write_rep(tmp_path / "empty", np.zeros((0, 3)))
    full = write_rep(tmp_path / "full", [[0, 0, 0]])
    for argv, msg in (([str(empty)], "holds no success"),
                      ([str(full), "--criteria", "osdr,wobble"], "unknown criterion wobble"),
                      ([str(full), "--trials", "0"], "--trials must be >= 1"),
                      ([str(tmp_path / "nowhere")], "no repertoire")):
        assert main(["robustness", *argv]) == 2
        err = capsys.readouterr().err
        assert err.startswith("e2r: error: ") and msg in err and err.count("\n") == 1, err
    assert main(["select", str(full), "--k", "2", "--out", "sel"]) == 2
    err = capsys.readouterr().err
    assert "no 'mdr' robustness scores" in err and err.count("\n") == 1


def test_farthest_point_sampling():
    x = np.array([[0.0], [0.1], [1.0], [0.9], [0.5]])
    assert farthest_point_sampling(x, 3, first=0).tolist() == [0, 2, 4]
    assert farthest_point_sampling(x, 9, first=4).tolist()[:3] == [4, 0, 2]
    assert len(farthest_point_sampling(x, 9)) == 5


def test_select_robust_and_diverse(tmp_path, capsys):
    # two clusters of robust grasps and one far fragile grasp
    b2 = [[0, 0, 0], [0.001, 0, 0], [0.3, 0, 0], [0.301, 0, 0], [1.0, 1.0, 1.0]]
    d = write_rep(tmp_path / "run", b2, scores=[0.9, 1.0, 0.8, 0.9, 0.1])
    assert main(["select", str(d), "--k", "2", "--out", "best"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["candidates"] == 4 and res["indices"] == [1, 3]  # the most robust, then the farthest robust one
    sel = load_repertoire(d / "best")
    assert len(sel) == 2 and np.array_equal(sel.b2, np.asarray(b2)[[1, 3]])
    assert np.array_equal(sel.path(1), np.repeat(np.asarray(b2)[[3]], 2, axis=0).astype(np.float32))
    assert sel.robustness.score("mdr").tolist() == [1.0, 0.9]
    assert json.loads((d / "best" / "summary.json").read_text())["successes"] == 2
    assert json.loads((d / "best" / "config.json").read_text())["run"]["robot"] == "kuka_claw"
    from e2r.analysis.report import plot

    assert {p.name for p in plot(d / "best")} == {"fig1_paths.png", "fig4_coverage.png"}  # e2r plot reads it
    # diversity alone, and a threshold nothing reaches
    assert select(d, 3, tmp_path / "any", min_robustness=0)["indices"] == [1, 4, 3]
    weak = write_rep(tmp_path / "weak", b2[:2], scores=[0.1, 0.3])
    with pytest.raises(E2RError, match=r"no grasp .* scores >= 0.8 on mdr \(best: 0.30\)"):
        select(weak, 2, "x")
    with pytest.raises(E2RError, match="between 0 and 1"):
        select(d, 2, "x", min_robustness=80)


def test_a_mujoco_mdr_selection_that_finds_nothing_points_to_pybullet(tmp_path):
    """Arm-noise criteria scored on MuJoCo rarely reach 0.8 (docs/robustness.md): the error says where to score."""
    weak = write_rep(tmp_path / "weak", [[0, 0, 0], [0.1, 0, 0]], scores=[0.0, 0.1])
    with pytest.raises(E2RError, match=r"\(best: 0.10\); lower --min-robustness$"):
        select(weak, 2, "x")  # scored on PyBullet (no physics recorded): the plain fix
    doc = json.loads((weak / "robustness.json").read_text())
    doc["physics"] = {"backend": "mujoco", "physics_revision": 4}
    (weak / "robustness.json").write_text(json.dumps(doc))
    with pytest.raises(E2RError, match=r"lower --min-robustness, or score on PyBullet \(e2r robustness .*weak "
                                       r"--sim pybullet --force\)"):
        select(weak, 2, "x")


def test_select_does_not_replace_a_selection_without_force(tmp_path, capsys):
    b2 = [[0, 0, 0], [0.3, 0, 0], [1.0, 1.0, 1.0]]
    d = write_rep(tmp_path / "run", b2, scores=[0.9, 1.0, 0.8])
    assert main(["select", str(d), "--k", "2", "--out", "best"]) == 0
    capsys.readouterr()
    before = {p.name: p.read_bytes() for p in (d / "best").iterdir()}
    assert main(["select", str(d), "--k", "1", "--out", "best", "--min-robustness", "0"]) == 2
    err = capsys.readouterr().err
    assert "already holds a selection" in err and "--force" in err and err.count("\n") == 1, err
    assert {p.name: p.read_bytes() for p in (d / "best").iterdir()} == before  # untouched
    # --force replaces it as a whole: the old selection's scores do not stay beside a selection without them
    bare = write_rep(tmp_path / "bare", b2)
    assert main(["select", str(bare), "--k", "2", "--out", str(d / "best"), "--min-robustness", "0", "--force"]) == 0
    capsys.readouterr()
    assert not (d / "best" / "robustness.npz").exists() and len(load_repertoire(d / "best")) == 2
    # a folder that is not a selection, a file, and the run itself
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "a.txt").write_text("keep")
    (tmp_path / "file").write_text("x")
    for out, msg in ((tmp_path / "notes", "non-empty folder that is not an e2r selection"),
                     (tmp_path / "file", "is not a directory"), (".", "is the run")):
        assert main(["select", str(d), "--k", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1, err
    assert sorted(p.name for p in (tmp_path / "notes").iterdir()) == ["a.txt"]
    assert len(load_repertoire(d)) == 3
