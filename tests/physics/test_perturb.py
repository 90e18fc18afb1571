"""Perturbed rollouts (e2r.physics.perturb + World.evaluate(perturbations=...)), real PyBullet."""

from dataclasses import fields

import numpy as np
import pytest

from e2r.errors import E2RError
from e2r.outcome import Outcomes
from e2r.physics.perturb import RECORD_FIELDS, Perturbation, PerturbedOutcomes

pytestmark = pytest.mark.sim


def _same(a: Outcomes, b: Outcomes) -> bool:
    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name), equal_nan=getattr(a, f.name).dtype.kind == "f")
               for f in fields(Outcomes))


def test_perturbation_is_applied_recorded_and_undone(claw_task, claw_genomes):
    w = claw_task.world
    g = claw_genomes["success"][:1]
    nominal = w.evaluate(g)
    mass0, lat0, roll0, spin0 = w.object_dynamics()
    p = Perturbation(object_offset=(0.03, 0.0, 0.0), object_rotation=(0.0, 0.0, 0.3), rolling_friction=0.02,
                     spinning_friction=0.2, mass_scale=2.0, joint_offset=(0.01,) * 7, arm_noise=(0.004,) * 7,
                     noise_seed=3)
    out = claw_task.evaluate(g, [p])  # the public API: GraspTask.evaluate(genomes, perturbations)
    assert isinstance(out, PerturbedOutcomes)
    rec = dict(zip(RECORD_FIELDS, out.perturbation[0]))
    assert rec["dx"] == 0.03 and rec["dyaw"] == 0.3 and rec["noise_seed"] == 3
    assert rec["mass"] == pytest.approx(2 * mass0) and rec["rolling_friction"] == pytest.approx(0.02)
    assert rec["spinning_friction"] == pytest.approx(0.2) and rec["lateral_friction"] == lat0
    assert rec["joint_offset_6"] == 0.01 and np.isnan(rec["joint_offset_7"]) and rec["arm_noise_0"] == 0.004
    assert not _same(out, nominal)  # a 3 cm shift and a 17 degree turn change the rollout
    # the next plain rollout is the settled scene again, bit for bit
    again = w.evaluate(g)
    assert _same(again, nominal)
    assert w.object_dynamics() == (mass0, lat0, roll0, spin0)
    # None entries and an empty perturbation are the nominal rollout
    both = w.evaluate(np.vstack([g, g]), [None, Perturbation()])
    assert _same(both[0], nominal) and _same(both[1], nominal)
    assert np.isnan(both.perturbation[0]).all() and both.perturbation[1][0] == 0.0


def test_same_perturbation_same_outcome(claw_task, claw_genomes):
    w = claw_task.world
    g = claw_genomes["success"][:1]
    p = Perturbation(object_offset=(0.004, -0.003, 0.0), arm_noise=(0.003,) * 7, noise_seed=11)
    a = w.evaluate(g, [p])
    w.evaluate(claw_genomes["push"])  # another rollout in between
    b = w.evaluate(g, [p])
    assert _same(a, b) and np.array_equal(a.perturbation, b.perturbation, equal_nan=True)


def test_bad_perturbation():
    with pytest.raises(E2RError, match="mass_scale"):
        Perturbation(mass_scale=0.0)
    with pytest.raises(E2RError, match="rolling_friction"):
        Perturbation(rolling_friction=-1.0)
    with pytest.raises(E2RError, match="object_offset"):
        Perturbation(object_offset=(0.0, 1.0))


def test_perturbation_on_mujoco(claw_genomes):
    """The same hook on the MuJoCo backend, when it is there: applied, recorded, undone."""
    import importlib.util

    if importlib.util.find_spec("mujoco") is None or importlib.util.find_spec("e2r.physics.mujoco") is None:
        pytest.skip("no MuJoCo backend in this installation")
    from e2r import make_task

    task = make_task("kuka_claw", "pb_mug", backend="mujoco")
    try:
        g = claw_genomes["success"][:1]
        nominal = task.evaluate(g)
        mass0 = task.world.object_dynamics()[0]
        p = Perturbation(object_offset=(0.03, 0.0, 0.0), mass_scale=2.0, arm_noise=(0.004,) * 7, noise_seed=3)
        out = task.evaluate(g, [p])
        rec = dict(zip(RECORD_FIELDS, out.perturbation[0]))
        assert rec["dx"] == 0.03 and rec["mass"] == pytest.approx(2 * mass0) and rec["noise_seed"] == 3
        assert not _same(out, nominal)
        assert _same(task.evaluate(g), nominal) and task.world.object_dynamics()[0] == mass0
    finally:
        task.close()
