"""Real PyBullet rollouts on the default task (kuka_claw + pb_mug)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from e2r._pybullet import pb

pytestmark = pytest.mark.sim


def test_scene_settles_with_object_on_table(claw_task):
    w = claw_task.world
    rest = np.array(w.info.rest_position)
    assert w.info.settle_speed < 1e-3
    assert abs(rest[2] - w.robot_spec.scene.top_z) < 0.01  # pb_mug's centre of mass is at its bottom
    # the saved state is at rest: one more second with the robot idle moves the object < 1 mm.
    # Contacts are checked after a step: getContactPoints reports the last step's contacts, and
    # World.reset's collision pass (far from the table) leaves none behind whatever ran before.
    w.reset()
    pb.stepSimulation(physicsClientId=w.cid)
    assert pb.getContactPoints(w.obj, w.table, physicsClientId=w.cid)
    for _ in range(239):
        pb.stepSimulation(physicsClientId=w.cid)
    drift = np.linalg.norm(np.array(pb.getBasePositionAndOrientation(w.obj, physicsClientId=w.cid)[0]) - rest)
    assert drift < 1e-3


def test_physics_settings_are_explicit(claw_task):
    w = claw_task.world
    params = pb.getPhysicsEngineParameters(physicsClientId=w.cid)
    assert params["fixedTimeStep"] == pytest.approx(1 / 240)
    assert params["numSolverIterations"] == 50
    assert claw_task.describe()["sim"]["deterministic_overlapping_pairs"] == 1


def test_initial_configuration_is_away_from_the_object(claw_task):
    w = claw_task.world
    w.reset()
    ee = np.array(pb.getLinkState(w.robot, w.robot_spec.ee_link, computeForwardKinematics=1, physicsClientId=w.cid)[4])
    assert np.linalg.norm(ee - np.array(w.info.rest_position)) > 0.7
    assert ee[2] > w.robot_spec.scene.top_z + 0.5  # far above the table: no pre-positioning


def assert_touch_rules(task, genomes, out):
    """What the controller guarantees of any rollout: the closing step is the genome's
    (``closing_step``, in 0..S); a touch is recorded at a control step, so touched implies
    0 <= t_touch < T and untouched implies t_touch == -1; success implies touched implies valid;
    and the stored descriptors follow (b2 and b5 defined iff touched, b3 iff success, b1 and b4
    iff valid)."""
    c = task.controller
    np.testing.assert_array_equal(out.t_close, [c.closing_step(g) for g in c.check(genomes)])
    assert ((out.t_close >= 0) & (out.t_close <= c.S)).all()
    t = out.t_touch
    assert ((0 <= t[out.touched]) & (t[out.touched] < c.T)).all()
    assert (t[~out.touched] == -1).all()
    assert not (out.success & ~out.touched).any() and not (out.touched & ~out.valid).any()
    defined = {name: ~np.isnan(getattr(out, name)).any(axis=1) for name in ("b1", "b2", "b3", "b4", "b5")}
    for name, flag in (("b1", out.valid), ("b2", out.touched), ("b3", out.success), ("b4", out.valid),
                       ("b5", out.touched)):
        np.testing.assert_array_equal(defined[name], flag, err_msg=name)


def test_never_touching_genome_leaves_object_unmoved(claw_task, claw_genomes):
    out = claw_task.evaluate(claw_genomes["no_touch"])
    assert_touch_rules(claw_task, claw_genomes["no_touch"], out)
    assert out.valid[0] and not out.touched[0] and not out.success[0]
    assert out.t_touch[0] == -1
    np.testing.assert_allclose(out.b1[0], claw_task.world.info.rest_position, atol=1e-3)
    # eligibility of the authors' qd_grasp code (default): b1 and b4 only
    assert [n for n, m in out.eligible.items() if m[0]] == ["b1", "b4"]
    assert not np.isnan(out.b4[0]).any()
    for name in ("b2", "b3", "b5"):
        assert np.isnan(getattr(out, name)[0]).all()
    assert [n for n, m in out.eligible_under("morel").items() if m[0]] == ["b1"]
    assert np.isnan(out.contact_point[0]).all()
    assert not np.isnan(out.ee_path[0]).any()  # never touched: the whole path is kept


def test_pushing_genome_touches_without_success(claw_task, claw_genomes):
    out = claw_task.evaluate(claw_genomes["push"])
    assert_touch_rules(claw_task, claw_genomes["push"], out)
    assert out.valid[0] and out.touched[0] and not out.success[0]
    assert out.t_touch[0] == claw_genomes["push_t_touch"][0]
    assert np.linalg.norm(out.b1[0] - np.array(claw_task.world.info.rest_position)) > 0.01
    # default (authors' qd_grasp code): b1, b2, b4, b5; b3 (orientation at touch) only for successes
    assert [n for n, m in out.eligible.items() if m[0]] == ["b1", "b2", "b4", "b5"]
    assert np.isnan(out.b3[0]).all()
    for name in ("b1", "b2", "b4", "b5"):
        assert not np.isnan(getattr(out, name)[0]).any()
    np.testing.assert_allclose(out.ee_path[0, out.t_touch[0]], out.b2[0], atol=1e-6)  # b2 = pose at t_touch
    assert [n for n, m in out.eligible_under("morel").items() if m[0]] == ["b1", "b4", "b5"]


def test_stored_grasps_succeed(claw_task, claw_genomes):
    g = claw_genomes["success"]
    out = claw_task.evaluate(g)
    assert out.success.all() and out.valid.all() and out.touched.all()
    np.testing.assert_array_equal(out.t_touch, claw_genomes["success_t_touch"])
    assert (out.lift >= claw_task.robot.success.lift_height).all()
    assert_touch_rules(claw_task, g, out)
    for convention in ("qd_grasp", "morel"):  # a success has all five under both conventions
        for name in ("b1", "b2", "b3", "b4", "b5"):
            assert out.eligible_under(convention)[name].all() and not np.isnan(getattr(out, name)).any()
    np.testing.assert_allclose(np.linalg.norm(out.b3, axis=1), 1.0)
    assert (out.b3[:, 3] >= 0).all() and (out.b5[:, 3] >= 0).all()
    # path: defined up to and including t_touch, NaN afterwards; b2 is its last point
    for i, tt in enumerate(out.t_touch):
        assert not np.isnan(out.ee_path[i, : tt + 1]).any() and np.isnan(out.ee_path[i, tt + 1 :]).all()
        np.testing.assert_allclose(out.ee_path[i, tt], out.b2[i], atol=1e-6)
    # the first contact point lies on the mug (its AABB is about 9 x 13 x 11 cm, origin at the bottom)
    cp = out.contact_point
    assert (np.abs(cp[:, 0]) < 0.06).all() and (cp[:, 1] > -0.06).all() and (cp[:, 1] < 0.1).all()
    assert (cp[:, 2] > -0.01).all() and (cp[:, 2] < 0.12).all()


def test_failed_grasp_keeps_its_outcome(claw_task, claw_genomes):
    out = claw_task.evaluate(claw_genomes["failed_grasps"])
    assert_touch_rules(claw_task, claw_genomes["failed_grasps"], out)
    assert not out.success.any()
    np.testing.assert_array_equal(out.t_touch, claw_genomes["failed_grasps_t_touch"])


def test_self_collision_ends_rollout_as_invalid(claw_task, claw_genomes):
    out = claw_task.evaluate(claw_genomes["self_collision"])
    assert_touch_rules(claw_task, claw_genomes["self_collision"], out)
    assert out.self_collision.all() and not out.valid.any() and not out.success.any()
    for mask in out.eligible.values():
        assert not mask.any()


def _fields(out):
    return {k: v for k, v in vars(out).items()}


def test_same_genome_is_bit_identical_twice_and_after_others(claw_task, claw_genomes):
    g = np.vstack([claw_genomes["success"][:1], claw_genomes["push"]])
    first = claw_task.evaluate(g)
    second = claw_task.evaluate(g)
    claw_task.evaluate(np.random.default_rng(3).uniform(-1, 1, (3, claw_task.genome_dim)))
    third = claw_task.evaluate(g[::-1])[::-1]
    for a, b, c in zip(_fields(first).values(), _fields(second).values(), _fields(third).values()):
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(a, c)


def test_bit_identical_in_a_fresh_process(claw_task, claw_genomes, tmp_path):
    g = np.vstack([claw_genomes["success"][:1], claw_genomes["push"]])
    np.save(tmp_path / "g.npy", g)
    here = claw_task.evaluate(g)
    code = (
        "import numpy as np, sys; from e2r import make_task; "
        f"o = make_task().evaluate(np.load({str(tmp_path / 'g.npy')!r})); "
        f"np.savez({str(tmp_path / 'o.npz')!r}, b1=o.b1, b4=o.b4, b5=o.b5, t=o.t_touch, s=o.success, p=o.ee_path)"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
    with np.load(tmp_path / "o.npz") as there:
        np.testing.assert_array_equal(there["b1"], here.b1)
        np.testing.assert_array_equal(there["b4"], here.b4)
        np.testing.assert_array_equal(there["b5"], here.b5)
        np.testing.assert_array_equal(there["t"], here.t_touch)
        np.testing.assert_array_equal(there["s"], here.success)
        np.testing.assert_array_equal(there["p"], here.ee_path)


def test_half_way_moves_only_b4_b5_in_a_rollout(claw_task, claw_genomes):
    """A stored success rolled out with half_way = 0.25: b4, b5 are the end-effector pose read by
    the per-step hook at step T/4 = 125 of the default world's rollout (an independent read-out,
    not the recording code); everything else is the default rollout's, bit for bit."""
    from e2r import make_task
    from e2r.assets.specs import SimConfig
    from e2r.outcome import canonical_quaternion

    g = claw_genomes["success"][0]
    seen = {}
    world = claw_task.world
    default = world.rollout_one(g, on_step=lambda t: seen.__setitem__(t, world.ee_pose()) if t in (125, 250) else None)
    quarter_task = make_task("kuka_claw", "pb_mug", sim=SimConfig(half_way=0.25), backend="pybullet")
    try:
        quarter = quarter_task.world.rollout_one(g)
    finally:
        quarter_task.close()
    np.testing.assert_array_equal(default.b4[0], seen[250][0])
    np.testing.assert_array_equal(quarter.b4[0], seen[125][0])
    np.testing.assert_array_equal(quarter.b5[0], canonical_quaternion(np.asarray(seen[125][1])))
    assert not np.allclose(quarter.b4[0], default.b4[0])
    for name in ("valid", "success", "touched", "t_touch", "t_close", "b1", "b2", "b3", "contact_point", "lift"):
        np.testing.assert_array_equal(getattr(quarter, name), getattr(default, name), err_msg=name)
