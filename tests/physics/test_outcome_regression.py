"""Speed-ups must not change outcomes: stored successes and failures of each robot (made before
any rollout-cost change, tests/fixtures/make_fixtures.py regression) keep their success flag,
validity and t_touch, on the serial and the process-pool executors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.sim

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


def _check(task, name: str) -> None:
    with np.load(FIXTURES / f"regression_{name}.npz") as d:
        ref = {k: d[k] for k in d.files}
    out = task.evaluate(ref["genomes"])
    assert ref["success"].any() and (~ref["success"]).any()
    np.testing.assert_array_equal(out.success, ref["success"])
    np.testing.assert_array_equal(out.valid, ref["valid"])
    np.testing.assert_array_equal(out.t_touch, ref["t_touch"])


def test_kuka_claw_outcomes_unchanged(claw_task):
    _check(claw_task, "kuka_claw")


@pytest.mark.parametrize("robot", ["baxter_2f", "kuka_allegro"])
def test_asset_robot_outcomes_unchanged(robot):
    from e2r import make_task

    task = make_task(robot, "pb_mug")
    try:
        _check(task, robot)
    finally:
        task.close()


def test_process_pool_keeps_the_outcomes(claw_task):
    from e2r.runs.executors import ProcessExecutor

    with np.load(FIXTURES / "regression_kuka_claw.npz") as d:
        g, success, t_touch = d["genomes"], d["success"], d["t_touch"]
    with ProcessExecutor(claw_task, workers=2) as ex:
        out = ex.evaluate(g)
    np.testing.assert_array_equal(out.success, success)
    np.testing.assert_array_equal(out.t_touch, t_touch)
