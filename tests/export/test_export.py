"""``e2r export``: re-run grasps (real PyBullet) and write json / csv / robomimic-style hdf5."""

import csv
import json

import numpy as np
import pytest

from export_helpers import write_run
from e2r.cli import main
from e2r.errors import E2RError
from e2r.export import _parse_indices, export
from e2r.export.trajectory import CONTACT_FLAGS, record_grasp

pytestmark = pytest.mark.sim


def test_recording_is_the_runs_rollout_and_its_command(claw_task, claw_successes):
    g, out = claw_successes
    w = claw_task.world
    a = record_grasp(w, g[0], index=0, stored_t_touch=int(out.t_touch[0]))
    b = record_grasp(w, g[0])
    assert a.success and a.reproduced and a.t_touch == int(out.t_touch[0])
    for name in ("arm_command", "gripper_command", "arm_position", "ee_pose", "object_pose", "contacts"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name  # bit-identical re-runs
    ctl, r = claw_task.controller, claw_task.robot
    T, hold = ctl.T, int(round(r.success.hold_s / claw_task.sim.time_step / r.sim_steps_per_control))
    assert len(a) == T + hold and len(a.state_time) == len(a) + 1
    dt = claw_task.sim.time_step * r.sim_steps_per_control
    assert np.allclose(np.diff(a.command_time), dt) and a.command_time[0] == 0.0
    assert np.allclose(a.state_time, np.arange(len(a) + 1) * dt)
    plan = ctl.plan(ctl.check(g[0])[0])
    tc = plan.t_close
    assert a.t_close == tc
    assert np.array_equal(a.arm_command[:tc], plan.arm[:tc])  # the reference before closing
    assert np.array_equal(a.arm_command[tc + ctl.C:T], plan.arm[tc + ctl.C:T])  # and after it
    assert np.all(a.arm_command[tc:tc + ctl.C] == a.arm_position[tc])  # frozen where it is when closing starts
    assert np.all(a.arm_command[T:] == a.arm_position[T])  # the hold
    assert np.array_equal(a.gripper_fraction[:T], plan.grip) and np.all(a.gripper_fraction[T:] == 1.0)
    assert np.allclose(a.gripper_command[0], r.gripper_open) and np.allclose(a.gripper_command[-1], r.gripper_closed)
    assert np.isfinite(a.arm_command).all()
    # the measured state follows the command; touch starts at t_touch (state t_touch + 1)
    err = np.abs(a.arm_command[:tc] - a.arm_position[1:tc + 1])
    assert np.median(err) < 0.02 and err.max() < 0.5  # velocity-limited motors lag behind fast moves
    assert not a.contacts[: a.t_touch + 1, 0].any() and a.contacts[a.t_touch + 1, 0]
    assert a.object_pose[-1, 2] - a.object_pose[0, 2] > r.success.lift_height  # lifted


def test_json_export(claw_run, tmp_path):
    res = export(claw_run, "json", tmp_path / "j", indices=[2, 0])
    assert res["grasps"] == 2 and res["reproduced"] == 2 and res["bytes"] > 0
    index = json.loads((tmp_path / "j" / "index.json").read_text())
    assert index["arm_joints"] == [f"J{i}" for i in range(7)] and index["arm_units"] == ["rad"] * 7
    assert index["control_period_s"] == pytest.approx(1 / 60) and [g["index"] for g in index["grasps"]] == [2, 0]
    doc = json.loads((tmp_path / "j" / "grasp_00002.json").read_text())
    n = doc["commands"]
    assert len(doc["command"]["time_s"]) == len(doc["command"]["arm_positions"]) == n
    assert len(doc["command"]["arm_positions"][0]) == 7 and len(doc["command"]["gripper_positions"][0]) == 4
    assert len(doc["measured"]["ee_pose"]) == n + 1 and len(doc["measured"]["ee_pose"][0]) == 7
    assert doc["success"] and doc["reproduced"] and doc["rollout_index"] == 2
    assert set(f"contact_{f}" for f in CONTACT_FLAGS) <= set(doc["measured"])


def test_csv_export_with_robustness_scores(claw_run, tmp_path):
    run = tmp_path / "run"
    import shutil

    shutil.copytree(claw_run, run)
    np.savez(run / "robustness.npz", osdr=np.array([0.9, 0.1, np.nan]), mdr_score=np.array([0.5, 0.4, 0.3]),
             seed=np.array(3))
    export(run, "csv", tmp_path / "c", indices=[0, 2])
    rows = list(csv.DictReader(open(tmp_path / "c" / "grasps.csv")))
    assert [r["index"] for r in rows] == ["0", "2"]
    assert rows[0]["robustness_osdr"] == "0.9" and rows[1]["robustness_osdr"] == "" and rows[1]["robustness_mdr"] == "0.3"
    with open(tmp_path / "c" / "grasp_00000_command.csv") as fh:
        head = next(csv.reader(fh))
        n = sum(1 for _ in fh)
    assert head[:2] == ["time_s", "J0 [rad]"] and "gripper_fraction" in head
    with open(tmp_path / "c" / "grasp_00000_measured.csv") as fh:
        mhead = next(csv.reader(fh))
        m = sum(1 for _ in fh)
    assert m == n + 1 and mhead[-4:] == [f"contact_{f}" for f in CONTACT_FLAGS]
    assert json.loads((tmp_path / "c" / "meta.json").read_text())["robustness_criteria"] == ["mdr", "osdr"]


def test_scores_of_e2r_robustness_are_read(claw_run, tmp_path):
    """The file of ``e2r robustness`` (scores of evaluated rows, ``grasp_index``) lands on repertoire rows."""
    import shutil

    from e2r.export.robustness import robustness_scores

    run = tmp_path / "run"
    shutil.copytree(claw_run, run)
    np.savez(run / "robustness.npz", grasp_index=np.array([2, 0]), osdr_score=np.array([0.25, 0.75]),
             osdr_lo=np.array([0.1, 0.5]), osdr_k=np.array([1, 3]), osdr_n=np.array([4, 4]))
    from e2r.analysis.robustness import FORMAT

    (run / "robustness.json").write_text(json.dumps({"format": FORMAT, "trials": {"osdr": 4}, "seed": 0}))
    s = robustness_scores(run, 3)
    assert list(s) == ["osdr"] and s["osdr"][0] == 0.75 and np.isnan(s["osdr"][1]) and s["osdr"][2] == 0.25
    export(run, "json", tmp_path / "j", indices=[2])
    doc = json.loads((tmp_path / "j" / "grasp_00002.json").read_text())
    assert doc["robustness_osdr"] == 0.25


@pytest.mark.parametrize("content", [b"", b"not an npz\n", b"PK\x03\x04truncated"])
@pytest.mark.parametrize("with_json", [False, True])
def test_corrupt_robustness_file_is_one_line_not_no_scores(claw_run, tmp_path, content, with_json):
    """A robustness.npz that is there but unreadable (empty, not an npz, a truncated zip), alone
    (the bare-npz layout) or beside its robustness.json: one E2RError line naming the file or run
    and the fix, from the reader and from export; not the "no scores" of a run without a file."""
    import shutil

    from e2r.errors import E2RError
    from e2r.export.robustness import robustness_scores

    run = tmp_path / "run"
    shutil.copytree(claw_run, run)
    (run / "robustness.npz").write_bytes(content)
    if with_json:
        from e2r.analysis.robustness import FORMAT

        (run / "robustness.json").write_text(json.dumps({"format": FORMAT, "trials": {"osdr": 4}, "seed": 0}))
    for call in (lambda: robustness_scores(run, 3), lambda: export(run, "csv", tmp_path / "c", indices=[0])):
        with pytest.raises(E2RError) as err:
            call()
        msg = str(err.value)
        assert "\n" not in msg and str(run) in msg and f"e2r robustness {run} --force" in msg
    assert not (tmp_path / "c" / "grasps.csv").exists()
    (run / "robustness.npz").unlink()
    if with_json:
        (run / "robustness.json").unlink()
    assert robustness_scores(run, 3) == {}  # no file: no scores, no error


def test_hdf5_robomimic_layout(claw_run, tmp_path):
    h5py = pytest.importorskip("h5py")
    out = tmp_path / "demo.hdf5"
    export(claw_run, "hdf5", out, indices=[0, 1], images=(32, 24))
    with h5py.File(out, "r") as f:
        data = f["data"]
        env = json.loads(data.attrs["env_args"])
        assert env["env_name"] == "e2r/kuka_claw/pb_mug" and env["type"] == 2
        assert env["env_kwargs"]["arm_joints"][0] == "J0"
        assert sorted(data) == ["demo_0", "demo_1"]
        total = 0
        for k in ("demo_0", "demo_1"):
            d = data[k]
            n = int(d.attrs["num_samples"])
            total += n
            assert d["actions"].shape == (n, 8) and d["rewards"].shape == (n,) and d["dones"].shape == (n,)
            assert d["dones"][-1] == 1 and d["dones"][:-1].sum() == 0
            assert d["rewards"][-1] == 1.0 and d["rewards"][0] == 0.0  # held during the hold, not at the start
            for grp in ("obs", "next_obs"):
                assert d[grp]["robot0_joint_pos"].shape == (n, 7) and d[grp]["robot0_eef_pos"].shape == (n, 3)
                assert d[grp]["robot0_eef_quat"].shape == (n, 4) and d[grp]["object"].shape == (n, 7)
                assert d[grp]["agentview_image"].shape == (n, 24, 32, 3) and d[grp]["agentview_image"].dtype == np.uint8
            assert np.array_equal(d["obs"]["robot0_joint_pos"][1:], d["next_obs"]["robot0_joint_pos"][:-1])
            assert d["obs"]["agentview_image"][0].std() > 0  # a picture, not a blank frame
        assert int(data.attrs["total"]) == total
        assert [x.decode() for x in f["mask"]["reproduced"][:]] == ["demo_0", "demo_1"]


def test_robomimic_reads_it_back_when_installed(claw_run, tmp_path):
    """Where robomimic is installed: its file utilities and its training dataset class read the file."""
    file_utils = pytest.importorskip("robomimic.utils.file_utils", reason="robomimic is not installed")
    import robomimic.utils.obs_utils as obs_utils
    from robomimic.utils.dataset import SequenceDataset

    out = tmp_path / "demo.hdf5"
    export(claw_run, "hdf5", out, indices=[0, 1])
    meta = file_utils.get_env_metadata_from_dataset(str(out))
    assert meta["env_name"] == "e2r/kuka_claw/pb_mug" and meta["env_kwargs"]["arm_joints"][0] == "J0"
    keys = ["robot0_joint_pos", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object"]
    obs_utils.initialize_obs_utils_with_obs_specs({"obs": {"low_dim": keys, "rgb": []}})
    shape = file_utils.get_shape_metadata_from_dataset(str(out), all_obs_keys=keys)
    assert shape["ac_dim"] == 8 and shape["all_shapes"]["object"] == [7]
    ds = SequenceDataset(hdf5_path=str(out), obs_keys=keys, dataset_keys=("actions", "rewards", "dones"),
                         load_next_obs=True, frame_stack=1, seq_length=10, pad_frame_stack=True, pad_seq_length=True,
                         get_pad_mask=False, goal_mode=None, hdf5_cache_mode="low_dim", hdf5_use_swmr=True,
                         hdf5_normalize_obs=False, filter_by_attribute=None)
    assert len(ds) == 2 * 560 and ds.n_demos == 2
    item = ds[100]
    assert item["actions"].shape == (10, 8) and item["obs"]["robot0_joint_pos"].shape == (10, 7)
    with h5py_file(out) as f:
        assert np.allclose(item["actions"][0], f["data/demo_0/actions"][100])


def h5py_file(path):
    import h5py

    return h5py.File(path, "r")


def test_select_a_sub_repertoire(claw_run, claw_task, claw_successes, tmp_path):
    g, out = claw_successes
    sel = claw_run / "selection"
    write_run(sel, claw_task, g[[2, 1]], out[np.array([2, 1])], rollout_index=[2, 1])
    res = export(claw_run, "json", tmp_path / "s", select="selection")
    assert res["grasps"] == 2
    assert [x["index"] for x in json.loads((tmp_path / "s" / "index.json").read_text())["grasps"]] == [2, 1]
    other = tmp_path / "other"
    write_run(other, claw_task, g[[5]], out[np.array([5])], rollout_index=[99])
    with pytest.raises(E2RError, match="not a success of"):
        export(claw_run, "json", tmp_path / "s2", select=other)


def test_bad_input_is_one_line(claw_run, claw_task, tmp_path, monkeypatch, capsys):
    empty = write_run(tmp_path / "empty", claw_task, np.zeros((0, claw_task.genome_dim)), None)
    with pytest.raises(E2RError, match="empty.*run it longer"):
        export(empty, "json", tmp_path / "e")
    with pytest.raises(E2RError, match="unknown export format 'zarr'; choose one of json, csv, hdf5, lerobot"):
        export(claw_run, "zarr", tmp_path / "z")
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(E2RError, match="cannot write .*choose a writable --out"):
        export(claw_run, "json", blocker / "sub" / "out")
    (tmp_path / "exists").mkdir()
    with pytest.raises(E2RError, match="already exists; add --force"):
        export(claw_run, "json", tmp_path / "exists")
    with pytest.raises(E2RError, match="out of range"):
        export(claw_run, "json", tmp_path / "r", indices=[3])
    with pytest.raises(E2RError, match="--indices expects"):
        _parse_indices("a-b")
    assert _parse_indices("0,3,5-7") == [0, 3, 5, 6, 7]
    with pytest.raises(E2RError, match="use --format hdf5 or lerobot"):
        export(claw_run, "csv", tmp_path / "i", images=(32, 32))
    monkeypatch.setitem(__import__("sys").modules, "h5py", None)  # h5py not installed
    with pytest.raises(E2RError, match=r"needs h5py: pip install 'e2r\[export\]'"):
        export(claw_run, "hdf5", tmp_path / "x.hdf5")
    assert not (tmp_path / "x.hdf5").exists() and not (tmp_path / "e").exists()
    campaign = tmp_path / "camp"
    campaign.mkdir()
    (campaign / "campaign.json").write_text("{}")
    with pytest.raises(E2RError, match="is a campaign; export one of its runs"):
        export(campaign, "json", tmp_path / "cc")
    # the command line: one line, exit status 2, no traceback
    assert main(["export", str(claw_run), "--format", "zarr", "--out", str(tmp_path / "q")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("e2r: error: unknown export format") and "Traceback" not in err


def test_cli_export_prints_one_json_line(claw_run, tmp_path, capsys):
    assert main(["export", str(claw_run), "--format", "json", "--indices", "1", "--out", str(tmp_path / "o"),
                 "--no-progress"]) == 0
    res = json.loads(capsys.readouterr().out.strip())
    assert res["grasps"] == 1 and res["reproduced"] == 1 and res["format"] == "json"


def test_an_empty_indices_range_and_a_bad_images_size_are_named(tmp_path, capsys):
    with pytest.raises(E2RError, match="--indices range 3-1 is empty .*write 1-3"):
        _parse_indices("3-1")
    assert _parse_indices("2-2") == [2]
    assert main(["export", str(tmp_path), "--format", "hdf5", "--out", str(tmp_path / "x.hdf5"), "--images", "84"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--images expects WIDTHxHEIGHT" in err and "--size" not in err, err
