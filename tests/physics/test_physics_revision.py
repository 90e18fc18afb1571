"""e2r's physics revision: a deliberate change of the simulated system bumps it; every run records
it and runs of two revisions are never mixed (resume, compare)."""

import json

import pytest

from e2r import E2RError, make_task
from e2r.runs.campaign import _check_system
from e2r.physics import PHYSICS_REVISION
from e2r.runs.rundir import check_same_system, recorded_task


def check_backend_of(d, task):
    """The check of ``e2r run --resume`` (run.run calls exactly this)."""
    check_same_system(d, recorded_task(d), task.describe(), "start a new run in another DIR")


def test_every_backend_has_a_revision_recorded_in_the_task_description():
    from e2r.physics import BACKENDS

    assert set(PHYSICS_REVISION) == set(BACKENDS)
    task = make_task("kuka_claw", "pb_mug")
    assert task.describe()["physics_revision"] == PHYSICS_REVISION["pybullet"] == 2


def test_resume_refuses_another_revision(tmp_path):
    task = make_task("kuka_claw", "pb_mug")
    described = task.describe()
    (tmp_path / "config.json").write_text(json.dumps({"run": {}, "task": described}))
    check_backend_of(tmp_path, task)  # the same revision: fine
    described["physics_revision"] = 1
    (tmp_path / "config.json").write_text(json.dumps({"run": {}, "task": described}))
    with pytest.raises(E2RError, match="physics revision 1 of pybullet and this e2r simulates revision 2"):
        check_backend_of(tmp_path, task)
    del described["physics_revision"]  # a run made before the field existed is revision 1
    (tmp_path / "config.json").write_text(json.dumps({"run": {}, "task": described}))
    with pytest.raises(E2RError, match="physics revision 1"):
        check_backend_of(tmp_path, task)


def test_campaign_refuses_a_kept_run_of_another_revision(tmp_path):
    task = make_task("kuka_claw", "pb_mug")
    described = task.describe()
    (tmp_path / "config.json").write_text(json.dumps({"run": {}, "task": described}))
    _check_system(tmp_path, "kuka_claw", "pb_mug", "pybullet", {})  # same revision and digest: fine
    described["physics_revision"] = 1
    (tmp_path / "config.json").write_text(json.dumps({"run": {}, "task": described}))
    with pytest.raises(E2RError, match="revision 1 of pybullet .* would mix two simulated systems; use another --out"):
        _check_system(tmp_path, "kuka_claw", "pb_mug", "pybullet", {})


def test_campaign_refuses_a_kept_run_of_another_backend_or_version(tmp_path):
    task = make_task("kuka_claw", "pb_mug")
    described = task.describe()
    described["backend_version"] = "pybullet 3.2.5"
    (tmp_path / "config.json").write_text(json.dumps({"run": {}, "task": described}))
    with pytest.raises(E2RError, match="was run with pybullet 3.2.5 and this is pybullet .*install pybullet==3.2.5"):
        _check_system(tmp_path, "kuka_claw", "pb_mug", "pybullet", {})
    described["backend"] = "mujoco"
    (tmp_path / "config.json").write_text(json.dumps({"run": {}, "task": described}))
    with pytest.raises(E2RError, match="was run with the mujoco backend and this is pybullet.*use --sim mujoco"):
        _check_system(tmp_path, "kuka_claw", "pb_mug", "pybullet", {})


def test_a_run_without_a_task_description_is_not_checked(tmp_path):
    (tmp_path / "config.json").write_text(json.dumps({"run": {}}))
    check_backend_of(tmp_path, make_task("kuka_claw", "pb_mug"))
    assert recorded_task(tmp_path / "nowhere") == {}
