"""``e2r export`` and ``e2r view`` of a MuJoCo run: the grasps re-run in MuJoCo (real), drawn by a
PyBullet world of the same scene that is never stepped."""

import json
from pathlib import Path

import numpy as np
import pytest

from export_helpers import write_run
from e2r.export import export
from e2r.export.trajectory import drawing_world, record_grasp

mujoco = pytest.importorskip("mujoco")
pytestmark = pytest.mark.sim

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


@pytest.fixture(scope="module")
def mj_grasps():
    """The MuJoCo task of baxter_2f + gelatin_box and two of its stored scripted successes."""
    from e2r import make_task

    with np.load(FIXTURES / "baxter_2f_grasps_mujoco.npz") as z:
        g, tt = z["gelatin_box_success"][:2], z["gelatin_box_t_touch"][:2]
    task = make_task("baxter_2f", "gelatin_box", sim="mujoco")
    yield task, g, tt
    task.close()


def _mujoco_run(d: Path, task, g, tt) -> Path:
    out = task.evaluate(g)
    assert out.success.all() and np.array_equal(out.t_touch, tt)
    d = write_run(d, task, g, out)
    cfg = json.loads((d / "config.json").read_text())
    cfg["run"]["sim"] = "mujoco"
    (d / "config.json").write_text(json.dumps(cfg))
    return d


def test_a_mujoco_recording_is_the_runs_rollout(mj_grasps):
    task, g, tt = mj_grasps
    w = task.world
    view = drawing_world(w)
    assert view is not w and view.backend == "pybullet"
    try:
        a = record_grasp(w, g[0], index=0, stored_t_touch=int(tt[0]), view=view, links_every=8)
        b = record_grasp(w, g[0], view=view)
        assert a.success and a.reproduced
        for name in ("arm_position", "arm_velocity", "gripper_position", "ee_pose", "object_pose", "contacts"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), name  # bit-identical re-runs
        # state 0 is the restored scene: the object on the table and nothing else touching, even
        # though the previous rollout ended with the object in the hand
        assert a.contacts[0].tolist() == [False, False, False, True] == b.contacts[0].tolist()
        assert not a.contacts[:a.t_touch + 1, 0].any() and a.contacts[a.t_touch + 1, 0]  # first touch at t_touch
        assert a.object_pose[-1, 2] > a.object_pose[0, 2] + 0.05  # lifted and held
        # the end effector drawn in PyBullet is MuJoCo's site (forward kinematics of the same joints)
        w.rollout_one(g[0])
        assert np.allclose(a.ee_pose[-1, :3], w.ee_pose()[0], atol=1e-3)
        from e2r._pybullet import pb

        n_links = pb.getNumJoints(view.robot, physicsClientId=view.cid)
        assert a.link_poses.shape == (len(range(0, len(a) + 1, 8)) + (len(a) % 8 != 0), n_links + 1, 7)
        # recording changes nothing: the world evaluates as before
        assert np.array_equal(task.evaluate(g).t_touch, tt)
    finally:
        view.close()
    with pytest.raises(ValueError, match="drawing_world"):
        record_grasp(w, g[0])


def test_export_and_view_of_a_mujoco_run(mj_grasps, tmp_path):
    from e2r.export.view import build_view

    task, g, tt = mj_grasps
    d = _mujoco_run(tmp_path / "run", task, g, tt)
    res = export(d, "json", tmp_path / "out")
    assert res["grasps"] == 2 and res["reproduced"] == 2
    index = json.loads((tmp_path / "out" / "index.json").read_text())
    assert index["backend"] == "mujoco" and len(index["grasps"]) == 2
    assert all(x["reproduced"] for x in index["grasps"])
    page = build_view(d, tmp_path / "view.html", animate=2)
    assert page["paths"] == 2 and page["animated"] == 2
    html = (tmp_path / "view.html").read_text()
    assert html.count('"ok":true') == 2  # both animations reproduce the stored grasp
