"""``e2r replay``: a stored success re-evaluated (and rendered) reproduces itself (real PyBullet)."""

import argparse
import json
from dataclasses import fields

import numpy as np
import pytest

from e2r.core.archive import SuccessArchive
from e2r.errors import E2RError
from e2r.outcome import Outcomes, empty_outcomes
from e2r.export.replay import _Camera, _parse_size, add_replay_parser, replay
from e2r.runs.repertoire import save_repertoire

pytestmark = pytest.mark.sim

PICK = [0, 5]  # two fixture successes (t_touch 219 and 244)


def _write_run(d, task, genomes, outcomes) -> None:
    d.mkdir(parents=True, exist_ok=True)
    archive = SuccessArchive(genomes.shape[1])
    if len(genomes):
        archive.add(genomes, outcomes, np.arange(len(genomes)), np.zeros(len(genomes), np.int64))
    (d / "config.json").write_text(json.dumps({"run": {"robot": "kuka_claw", "object": "pb_mug", "algo": "e2r",
                                                       "seed": 0}}))
    save_repertoire(d, archive, meta={"robot": "kuka_claw", "object": "pb_mug", "algo": "e2r", "seed": 0,
                                      "genome_dim": task.genome_dim, "episode_steps": task.episode_steps})


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, claw_task, claw_genomes):
    g = claw_genomes["success"][PICK]
    out = claw_task.evaluate(g)
    assert out.success.all()
    d = tmp_path_factory.mktemp("replay") / "run"
    _write_run(d, claw_task, g, out)
    return d


def _assert_same(a: Outcomes, b: Outcomes) -> None:
    for f in fields(Outcomes):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert x.dtype == y.dtype, f.name
        assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), f.name


def test_hook_does_not_change_the_outcome(claw_task, claw_genomes):
    w = claw_task.world
    g = claw_genomes["success"][PICK[0]]
    camera = _Camera(w, (32, 24))
    calls = []

    def hook(t):  # renders (reads the scene) on some steps, as replay does
        calls.append(t)
        if t % 100 == 0:
            camera.frame()

    plain = w.evaluate(g[None])
    no_hook = w.rollout_one(g)
    hooked = w.rollout_one(g, on_step=hook)
    _assert_same(plain, no_hook)
    _assert_same(plain, hooked)
    assert plain.success[0]
    T, k = w.controller.T, w.robot_spec.sim_steps_per_control
    hold = -(-w._hold_steps // k)  # the hold phase, k physics steps per call
    assert calls == list(range(T + hold))
    # a failure (no hold phase) too
    miss = claw_genomes["push"][0]
    calls.clear()
    _assert_same(w.evaluate(miss[None]), w.rollout_one(miss, on_step=hook))
    assert calls == list(range(T))


def test_replay_reproduces_and_writes_a_gif(run_dir, tmp_path):
    from PIL import Image

    from e2r.runs.repertoire import load_repertoire

    gif = tmp_path / "out" / "grasp.gif"
    res = replay(run_dir, 1, gif=gif, every=60, size=(64, 48))
    stored = int(load_repertoire(run_dir).t_touch[1])
    assert res == {"index": 1, "success": True, "t_touch": stored, "stored_t_touch": stored, "reproduced": True,
                   "gif": str(gif), "frames": res["frames"]}
    assert res["frames"] > 1
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.size == (64, 48)
        assert im.n_frames == res["frames"] > 1


def test_cli_replay_prints_one_json_line(run_dir, capsys):
    parser = argparse.ArgumentParser()
    add_replay_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["replay", str(run_dir), "--index", "0"])
    assert args.func(args) == 0
    res = json.loads(capsys.readouterr().out.strip())
    assert res["reproduced"] and res["success"] and res["gif"] is None and res["frames"] == 0
    assert res["t_touch"] == res["stored_t_touch"]


def test_bad_index_empty_or_missing_run(run_dir, tmp_path, claw_task):
    for bad in (2, -1, 10):
        with pytest.raises(E2RError, match="out of range"):
            replay(run_dir, bad)
    empty = tmp_path / "empty"
    _write_run(empty, claw_task, np.zeros((0, claw_task.genome_dim)), None)
    with pytest.raises(E2RError, match="empty"):
        replay(empty, 0)
    with pytest.raises(E2RError, match="not found"):
        replay(tmp_path / "nowhere", 0)
    (empty / "config.json").write_text("{not json")
    with pytest.raises(E2RError, match="corrupt"):
        replay(empty, 0)
    (empty / "config.json").unlink()
    with pytest.raises(E2RError, match="config.json is missing"):
        replay(empty, 0)
    other = tmp_path / "other"  # genomes of another robot
    _write_run(other, claw_task, np.zeros((1, claw_task.genome_dim - 1)), empty_outcomes(1, claw_task.episode_steps))
    with pytest.raises(E2RError, match="genes"):
        replay(other, 0)
    with pytest.raises(E2RError, match="WIDTHxHEIGHT"):
        _parse_size("big")
    assert _parse_size("320x240") == (320, 240)


def test_gui_without_display_is_refused(run_dir, monkeypatch):
    monkeypatch.setattr("sys.platform", "linux")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(E2RError, match="no display for --gui; use --gif FILE"):
        replay(run_dir, 0, gui=True)


def test_a_grasp_that_no_longer_reproduces_is_reported_with_exit_status_1(claw_task, claw_genomes, tmp_path):
    """The robot pack of a run is edited after the run (the mug moved 20 cm): `e2r replay` reports
    the stored grasp as not reproduced and exits with 1. Unedited, the same pack reproduces it (0)."""
    import subprocess
    import sys

    pack = tmp_path / "assets" / "robots" / "kuka_claw_edit"
    pack.mkdir(parents=True)
    g = claw_genomes["success"][PICK[:1]]
    out = claw_task.evaluate(g)
    d = tmp_path / "run"
    _write_run(d, claw_task, g, out)
    doc = json.loads((d / "config.json").read_text())
    doc["run"]["robot"] = "kuka_claw_edit"
    (d / "config.json").write_text(json.dumps(doc))

    def replay_cli():
        res = subprocess.run([sys.executable, "-m", "e2r.cli", "replay", str(d), "--assets", str(tmp_path / "assets")],
                             capture_output=True, text=True)
        assert "Traceback" not in res.stderr, res.stderr
        return res.returncode, json.loads(res.stdout.strip().splitlines()[-1])

    pack.joinpath("robot.toml").write_text('extends = "kuka_claw"\n')  # the run's scene
    code, res = replay_cli()
    assert code == 0 and res["reproduced"] and res["t_touch"] == res["stored_t_touch"] == int(out.t_touch[0])
    x, y = claw_task.robot.scene.object_xy
    pack.joinpath("robot.toml").write_text(f'extends = "kuka_claw"\n[scene]\nobject_xy = [{x + 0.2}, {y}]\n')
    code, res = replay_cli()
    assert code == 1 and res["reproduced"] is False and res["success"] is False
    assert res["stored_t_touch"] == int(out.t_touch[0]) and res["t_touch"] != res["stored_t_touch"]


def test_replay_of_a_run_of_another_physics_revision_is_refused_in_one_line(run_dir, claw_task, tmp_path, capsys):
    """Refused (exit 2, one line naming the runs that do replay and --anyway) unless --anyway, which
    re-simulates it on today's system with a one-line warning."""
    import shutil

    from e2r.cli import main

    campaign = tmp_path / "c"
    old, same = (campaign / "runs" / "kuka_claw" / "pb_mug" / "e2r" / s for s in ("s0", "s1"))
    (campaign / "runs").mkdir(parents=True)
    (campaign / "campaign.json").write_text("{}")
    shutil.copytree(run_dir, old)
    shutil.copytree(run_dir, same)
    doc = json.loads((old / "config.json").read_text())
    doc["task"] = {**claw_task.describe(), "physics_revision": 1}
    (old / "config.json").write_text(json.dumps(doc))
    (same / "config.json").write_text(json.dumps({**doc, "task": claw_task.describe()}))
    with pytest.raises(E2RError, match="physics revision 1 of pybullet") as exc:
        replay(old, 0)
    assert "of this campaign's 2 kuka_claw + pb_mug runs: e2r/s1" in str(exc.value) and "--anyway" in str(exc.value)
    assert main(["replay", str(old)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("e2r: error: ") and "\n" not in err and "--anyway" in err
    res = replay(old, 0, anyway=True)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("e2r: warning: ") and "physics revision 1 of pybullet" in err[0]
    assert "the grasp is re-simulated on this e2r's system and may not reproduce" in err[0]
    assert res["reproduced"]  # replayed (PyBullet's revisions 1 and 2 agree on this grasp)
    replay(same, 0)  # the same system: no refusal, no warning
    assert capsys.readouterr().err == ""
