"""The MuJoCo backend: built from the same packs as PyBullet, the same rollout logic, exact and
deterministic (real MuJoCo and PyBullet, no mock)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytestmark = pytest.mark.sim

mujoco = pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def mj_claw():
    from e2r import make_task

    task = make_task("kuka_claw", "pb_mug", sim="mujoco")
    yield task
    task.close()


def test_one_rollout_definition():
    """Neither backend holds its own copy of the rollout, the success test or the descriptors."""
    from e2r.physics.base import PhysicsWorld
    from e2r.physics.mujoco import MuJoCoWorld
    from e2r.physics.pybullet import PyBulletWorld

    for cls in (PyBulletWorld, MuJoCoWorld):
        assert issubclass(cls, PhysicsWorld)
        for name in ("_rollout", "evaluate", "rollout_one", "_grasped", "shake", "release"):
            assert name not in cls.__dict__, f"{cls.__name__} overrides {name}"


@pytest.mark.parametrize("robot", ["kuka_claw", "baxter_2f", "kuka_allegro"])
def test_kinematics_match_pybullet(robot):
    """Every link's centre of mass and the end-effector frame are where PyBullet puts them (random joints)."""
    from e2r import make_task
    from e2r._pybullet import pb

    tm, tp = make_task(robot, "pb_mug", sim="mujoco"), make_task(robot, "pb_mug")
    w, p = tm.world, tp.world
    rng = np.random.default_rng(1)
    try:
        for _ in range(3):
            for lk in w.scene_model.robot:
                if lk.joint is None:
                    continue
                lo, hi = lk.range if lk.range else (-1.0, 1.0)
                q = rng.uniform(max(lo, -2.0), min(hi, 2.0))
                pb.resetJointState(p.robot, lk.index, q, physicsClientId=p.cid)
                w.d.qpos[w.m.jnt_qposadr[w.joint_id(lk.index)]] = q
            mujoco.mj_kinematics(w.m, w.d)
            for lk in w.scene_model.robot[1:]:
                ls = pb.getLinkState(p.robot, lk.index, computeForwardKinematics=1, physicsClientId=p.cid)
                body = mujoco.mj_name2id(w.m, mujoco.mjtObj.mjOBJ_BODY, f"link{lk.index}")
                assert np.linalg.norm(np.array(ls[0]) - w.d.xpos[body]) < 1e-5
            pos, orn = w.ee_pose()
            ls = pb.getLinkState(p.robot, tm.robot.ee_link, computeForwardKinematics=1, physicsClientId=p.cid)
            assert np.linalg.norm(np.array(ls[4]) - pos) < 1e-5
            assert 2.0 * np.arccos(min(1.0, abs(float(np.dot(orn, ls[5]))))) < 1e-3  # rad (PyBullet: float32)
    finally:
        tm.close()
        tp.close()


def test_servo_tracks_like_pybullet(mj_claw):
    """Position targets with the pack's velocity limit: the arm gets there at PyBullet's pace."""
    from e2r import make_task

    tp = make_task("kuka_claw", "pb_mug")
    try:
        target = np.array([0.5, 0.3, -0.4, 0.6, 0.2, -0.5, 0.3])
        traj = {}
        for name, w in (("pb", tp.world), ("mj", mj_claw.world)):
            w.reset()
            w.set_arm_targets(target)
            q = []
            for _ in range(60):
                w.step(4)
                q.append(np.array(w.arm_positions()))
            traj[name] = np.array(q)
        assert np.abs(traj["mj"][-1] - target).max() < 1e-3
        assert np.abs(traj["mj"] - traj["pb"]).max() < 0.05  # rad, along the whole 1 s move
    finally:
        tp.close()


def test_deterministic_in_any_order_and_on_a_process_pool(mj_claw):
    from e2r.runs.executors import ProcessExecutor

    g = np.random.default_rng(5).uniform(-1, 1, (6, mj_claw.genome_dim))
    a = mj_claw.evaluate(g)
    b = mj_claw.evaluate(g[::-1])
    for name in ("valid", "touched", "t_touch", "b1", "b4", "b5", "lift", "ee_path", "self_collision"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name)[::-1])
    with ProcessExecutor(mj_claw, workers=2) as ex:
        c = ex.evaluate(g)
    for name in ("valid", "touched", "t_touch", "b1", "b4", "b5", "lift", "ee_path", "self_collision"):
        np.testing.assert_array_equal(getattr(a, name), getattr(c, name))
    assert a.valid.any() and (a.table_contact | a.touched).any()


@pytest.mark.parametrize("robot", ["kuka_claw", "baxter_2f", "kuka_allegro"])
def test_every_object_settles_at_rest(robot):
    from e2r import make_task
    from e2r.physics.base import SETTLE_MAX_SLIDE

    for obj in ("pb_mug", "mug", "apple", "chips_can", "gelatin_box", "power_drill"):
        task = make_task(robot, obj, sim="mujoco")
        info = task.world.info  # an AssetError if it rolls, slides, tips over or is touched
        assert info.settle_speed < task.sim.rest_speed
        assert np.linalg.norm(np.array(info.rest_position[:2]) - task.robot.scene.object_xy) < SETTLE_MAX_SLIDE
        task.close()


def test_resume_refuses_another_backend(tmp_path, mj_claw):
    from e2r.errors import E2RError
    from e2r import make_task
    from e2r.runs.rundir import check_same_system, recorded_task

    (tmp_path / "config.json").write_text(json.dumps({"run": {}, "task": mj_claw.describe()}))
    fix = "start a new run in another DIR"
    check_same_system(tmp_path, recorded_task(tmp_path), mj_claw.describe(), fix)  # same backend and version: fine
    with pytest.raises(E2RError, match="was run with the mujoco backend and this is pybullet.*use --sim mujoco"):
        check_same_system(tmp_path, recorded_task(tmp_path), make_task("kuka_claw", "pb_mug").describe(), fix)


def test_config_records_the_backend(mj_claw):
    d = mj_claw.describe()
    assert d["backend"] == "mujoco" and d["backend_version"] == f"mujoco {mujoco.__version__}"
    assert d["mujoco"]["condim"] in (3, 4, 6)


def test_a_mesh_mujoco_cannot_read_is_one_line(tmp_path):
    """An OBJ collision mesh without faces: one AssetError naming the file and the fix."""
    from e2r.errors import AssetError
    from e2r import make_task
    from e2r.assets.specs import ObjectSpec

    verts = "".join(f"v {x} {y} {z}\n" for x in (-0.02, 0.02) for y in (-0.02, 0.02) for z in (0.0, 0.04))
    (tmp_path / "nofaces.obj").write_text("o a\n" + verts)
    for mesh in ("nofaces.obj",):
        (tmp_path / f"{mesh}.urdf").write_text(
            f'<robot name="o"><link name="b"><inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" izz="1e-4" '
            f'ixy="0" ixz="0" iyz="0"/></inertial><collision><geometry><mesh filename="{mesh}"/></geometry>'
            '</collision></link></robot>')
    bad = ObjectSpec(name="nofaces", model=str(tmp_path / "nofaces.obj.urdf"), root=str(tmp_path))
    task = make_task("kuka_claw", bad, sim="mujoco")
    with pytest.raises(AssetError, match=r"nofaces\.obj .*has no faces") as exc:
        task.world
    assert "\n" not in str(exc.value)


def _stored_mujoco_grasps(robot: str, limit: int = 2) -> list[tuple[str, np.ndarray, np.ndarray]]:
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "fixtures" / f"{robot}_grasps_mujoco.npz"
    if not path.exists():
        return []
    with np.load(path) as d:
        objs = [k[: -len("_success")] for k in d.files if k.endswith("_success") and len(d[k])]
        return [(o, d[f"{o}_success"][:1], d[f"{o}_t_touch"][:1]) for o in objs[:limit]]


@pytest.mark.parametrize("robot", ["baxter_2f", "kuka_allegro", "kuka_claw"])
def test_stored_mujoco_grasps_replay(robot):
    """Scripted grasps re-derived for MuJoCo (tests/fixtures/make_fixtures.py grasps --sim mujoco)
    still succeed with their stored t_touch."""
    from e2r import make_task

    stored = _stored_mujoco_grasps(robot)
    if not stored:
        pytest.skip(f"no stored MuJoCo grasp for {robot} (tests/fixtures/{robot}_grasps_mujoco.npz)")
    for obj, genomes, t_touch in stored:
        task = make_task(robot, obj, sim="mujoco")
        out = task.evaluate(genomes)
        assert out.success.all(), f"{robot} + {obj}"
        np.testing.assert_array_equal(out.t_touch, t_touch)
        task.close()


def test_every_pair_has_a_stored_mujoco_grasp():
    """All 18 robot x object pairs hold a scripted grasp on MuJoCo (make_fixtures.py grasps --sim mujoco)."""
    from pathlib import Path

    for robot in ("baxter_2f", "kuka_allegro", "kuka_claw"):
        with np.load(Path(__file__).resolve().parents[1] / "fixtures" / f"{robot}_grasps_mujoco.npz") as d:
            for obj in ("apple", "chips_can", "gelatin_box", "mug", "power_drill", "pb_mug"):
                assert len(d[f"{obj}_success"]) >= 1 and d[f"{obj}_success"].shape[1] == 22, (robot, obj)
                assert (d[f"{obj}_lift"] > 0.05).all(), (robot, obj)


LATE = [("baxter_2f", "power_drill"), ("kuka_allegro", "gelatin_box"), ("kuka_claw", "chips_can")]


@pytest.mark.parametrize("robot, obj", LATE, ids=[f"{r}-{o}" for r, o in LATE])
def test_the_wide_grid_grasps_replay(robot, obj):
    """The pairs that held only with make_fixtures.py's wide grid (lower, off-centre pinches; the
    Allegro palm higher and closer) replay as stored."""
    from pathlib import Path

    from e2r import make_task

    with np.load(Path(__file__).resolve().parents[1] / "fixtures" / f"{robot}_grasps_mujoco.npz") as d:
        g, tt, b1 = d[f"{obj}_success"][:1], d[f"{obj}_t_touch"][:1], d[f"{obj}_b1"][:1]
    task = make_task(robot, obj, sim="mujoco")
    try:
        out = task.evaluate(g)
        assert out.success.all() and out.valid.all(), f"{robot} + {obj}"
        np.testing.assert_array_equal(out.t_touch, tt)
        np.testing.assert_array_equal(out.b1, b1)  # bit-identical to the stored outcome
    finally:
        task.close()


def test_dask_local_cluster_is_bit_identical_to_serial(mj_claw):
    """MuJoCo rollouts on a Dask local cluster (2 workers) are those of the serial executor, bit for bit."""
    pytest.importorskip("dask.distributed")
    import sys
    from pathlib import Path

    from e2r.runs.executors import DaskExecutor, SerialExecutor

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "runs"))
    from test_executors import assert_same

    g = np.random.default_rng(11).uniform(-1, 1, (5, mj_claw.genome_dim))
    serial = SerialExecutor(mj_claw).evaluate(g)
    with DaskExecutor(mj_claw, workers=2, chunk_size=2) as ex:
        out = ex.evaluate(g)
    assert_same(serial, out)
    assert out.valid.any()


def test_e2r_resume_is_exact_on_mujoco(tmp_path):
    """A MuJoCo run stopped after generation 0 and resumed in a new world ends as the uninterrupted one."""
    import sys
    from pathlib import Path

    from e2r.runs.run import RunConfig, run

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "runs"))
    from test_run_resume import assert_same_run

    cfg = RunConfig(algo="e2r", budget=4 + 4 * 2, seed=0, sim="mujoco", params={"mu": 4, "lambda_": 4})
    run(cfg, tmp_path / "full", progress=False, executor="serial")
    run(cfg, tmp_path / "cut", progress=False, executor="serial", stop_after=1)
    run(cfg, tmp_path / "cut", resume=True, progress=False, executor="serial")
    assert_same_run(tmp_path / "full", tmp_path / "cut")
    assert json.loads((tmp_path / "cut" / "config.json").read_text())["task"]["backend"] == "mujoco"


def _mesh_object_pack(root, name: str, mesh: str) -> None:
    """A user object pack ``name`` in ``root``/objects whose collision mesh is the file ``mesh``."""
    pack = root / "objects" / name
    pack.mkdir(parents=True)
    (pack / f"{name}.urdf").write_text(
        f'<robot name="{name}"><link name="b"><inertial><mass value="0.1"/><inertia ixx="1e-4" iyy="1e-4" '
        f'izz="1e-4" ixy="0" ixz="0" iyz="0"/></inertial><collision><geometry><mesh filename="{mesh}"/></geometry>'
        '</collision></link></robot>')
    (pack / "object.toml").write_text(f'model = "{name}.urdf"\n')


@pytest.mark.parametrize("case", ["missing", "suffix"])
def test_a_pack_mujoco_cannot_build_is_one_cli_line(tmp_path, case):
    """A missing collision mesh file, or one MuJoCo cannot read (.dae): exit status 2 and one line
    naming the file and the fix, no traceback (e2r rollout --sim mujoco, a real subprocess)."""
    import os
    import subprocess
    import sys

    if case == "missing":
        _mesh_object_pack(tmp_path, "lost", "gone.obj")
        obj, want = "lost", ("gone.obj", "put the file there")
    else:
        _mesh_object_pack(tmp_path, "collada", "box.dae")
        (tmp_path / "objects" / "collada" / "box.dae").write_text("<COLLADA/>\n")
        obj, want = "collada", ("box.dae", "convert it to STL or OBJ")
    env = dict(os.environ, E2R_ASSETS=str(tmp_path))
    res = subprocess.run([sys.executable, "-m", "e2r.cli", "rollout", "--sim", "mujoco", "--object", obj, "--random", "1"],
                         capture_output=True, text=True, env=env)
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr, res.stderr
    assert all(w in res.stderr for w in want), res.stderr


def _spin_after(world, axis: int, perturbation, steps: int = 3) -> float:
    """|angular velocity| (rad/s, world frame) of the object ``steps`` physics steps after it is set
    spinning at 3 rad/s about world axis ``axis`` in the restored, perturbed scene."""
    world.reset(perturbation)
    d, a, b = world.d, world._obj_dadr, world._obj_body
    om = np.zeros(3)
    om[axis] = 3.0
    d.qvel[a + 3:a + 6] = d.xmat[b].reshape(3, 3).T @ om  # a free joint's angular velocity is in the body frame
    world.step(steps)
    return float(np.linalg.norm(d.xmat[b].reshape(3, 3) @ d.qvel[a + 3:a + 6]))


def test_spinning_and_rolling_friction_perturbations_act_in_mujoco():
    """condim 6: the pack's (PyBullet's) spinning and rolling coefficients are MuJoCo's torsional and
    rolling friction; a Perturbation of them changes the physics (an apple set spinning about the
    vertical, or rolling about a horizontal axis, on the table stops sooner), is recorded in the
    outcome, and the next restore puts the pack's values back."""
    import dataclasses

    from e2r import make_task
    from e2r.physics.perturb import Perturbation
    from e2r.physics.mujoco import SETTINGS, MuJoCoWorld

    task = make_task("kuka_claw", "apple")
    st = dataclasses.replace(SETTINGS, condim=6, spin_rolling="pack")
    w = MuJoCoWorld(task.robot, task.object, task.sim, settings=st)
    try:
        nominal = w.m.geom_friction.copy()
        assert w.object_dynamics()[2:] == (task.object.rolling_friction, task.object.spinning_friction)
        low, high = (_spin_after(w, 2, Perturbation(spinning_friction=v)) for v in (0.0, 0.4))
        assert high < 0.2 * low, (low, high)
        assert w.object_dynamics()[3] == 0.4
        low, high = (_spin_after(w, 0, Perturbation(rolling_friction=v), steps=12) for v in (0.0, 0.04))
        assert high < 0.2 * low, (low, high)
        assert w.object_dynamics()[2] == 0.04
        w.restore()
        np.testing.assert_array_equal(w.m.geom_friction, nominal)
        g = np.random.default_rng(3).uniform(-1, 1, (2, task.genome_dim))
        out = w.evaluate(g, perturbations=[Perturbation(rolling_friction=0.02, spinning_friction=0.2), None])
        from e2r.physics.perturb import RECORD_FIELDS

        rec = dict(zip(RECORD_FIELDS, out.perturbation[0]))
        assert (rec["rolling_friction"], rec["spinning_friction"]) == (0.02, 0.2)
        assert np.isnan(out.perturbation[1]).all()
    finally:
        w.close()
    # with fixed torsional / rolling coefficients the pack's are not used: recorded as NaN, perturbed or not
    fixed = MuJoCoWorld(task.robot, task.object, task.sim, settings=dataclasses.replace(st, spin_rolling="fixed"))
    try:
        fixed.reset(Perturbation(lateral_friction=0.7, rolling_friction=0.02, spinning_friction=0.2))
        mass, lat, roll, spin = fixed.object_dynamics()
        assert lat == 0.7 and np.isnan(roll) and np.isnan(spin)
    finally:
        fixed.close()


def test_a_coarser_mujoco_timestep_keeps_the_physics_step_count(mj_claw):
    """``stride``: MuJoCo steps once every ``stride`` physics steps of 1/240 s (the rollout counts the
    same steps); a stride that does not divide the control step is one AssetError naming the fix."""
    from e2r.errors import AssetError
    from e2r.physics.mujoco import MuJoCoSettings, MuJoCoWorld

    task = mj_claw
    w = MuJoCoWorld(task.robot, task.object, task.sim, settings=MuJoCoSettings(stride=2))
    try:
        dt = task.sim.time_step
        assert w.m.opt.timestep == pytest.approx(2 * dt)
        w.reset()
        t0 = w.d.time
        w.step(1)
        assert w.d.time == t0  # half a MuJoCo step: nothing yet
        w.step(1)
        assert w.d.time == pytest.approx(t0 + 2 * dt)
        w.step(4)
        assert w.d.time == pytest.approx(t0 + 6 * dt)
    finally:
        w.close()
    assert not mj_claw.world.m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)  # the default
    w = MuJoCoWorld(task.robot, task.object, task.sim, settings=MuJoCoSettings(refsafe=False))
    try:
        assert w.m.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_REFSAFE)
    finally:
        w.close()
    with pytest.raises(AssetError, match="divisor"):
        MuJoCoWorld(task.robot, task.object, task.sim, settings=MuJoCoSettings(stride=3))


def test_self_collision_is_detected_and_never_pushes(mj_claw, claw_genomes):
    """Touching links pass through each other (PyBullet loads robots without self-collision): the
    monitored pairs are detected (a rollout deeper than 1 mm is invalid) but never active: no
    robot-robot contact adds a constraint row (physics revision 3; at revision 2 they pushed)."""
    from e2r.physics.base import monitored_pairs
    from e2r.physics.mujoco import OBJECT, PAIR_GAP, PAIR_MARGIN, PLANE, TABLE

    w = mj_claw.world
    m = w.m
    parents = {lk.index: lk.parent for lk in w.scene_model.robot if lk.index >= 0}
    n_pairs = len(list(monitored_pairs(parents, len(w.scene_model.robot) - 1, w.robot_spec.ignored_pairs())))
    assert n_pairs > 0 and m.npair >= n_pairs  # one MuJoCo pair per geom pair of a link pair
    assert (m.pair_margin == PAIR_MARGIN).all() and (m.pair_gap == PAIR_GAP).all()
    assert PAIR_MARGIN + PAIR_GAP == pytest.approx(0.01)  # detected from 1 cm apart, as before
    seen = []

    def hook(t):
        d = w.d
        if d.ncon:
            codes = w._gcode[d.contact.geom[:d.ncon]]
            rr = ((codes[:, 0] | codes[:, 1]) & (OBJECT | TABLE | PLANE)) == 0
            if rr.any():
                seen.append((float(d.contact.dist[:d.ncon][rr].min()), bool((d.contact.exclude[:d.ncon][rr] == 0).any())))

    g = claw_genomes["self_collision"][:2]
    out = mj_claw.evaluate(g)
    assert out.self_collision.all() and not out.valid.any()
    w.rollout_one(g[0], on_step=hook)
    assert seen and min(dist for dist, _ in seen) < -1e-3  # penetrating pairs were detected ...
    assert not any(active for _, active in seen)  # ... and none was ever an active contact


def test_a_sleeping_object_rests_on_the_table_and_every_restore_wakes_it(mj_claw):
    """Physics revision 4 lets a resting object sleep (MuJoCo's mjENBL_SLEEP): its table contacts are
    then not computed, yet it is still on the table for the rollout's logic; which trees sleep is not
    in MuJoCo's state, so a restore wakes everything and outcomes stay bit-identical."""
    from e2r.physics.mujoco import SETTINGS, TABLE, OBJECT

    assert SETTINGS.sleep
    w = mj_claw.world
    ob = w._obj_body
    g = np.random.default_rng(5).uniform(-1, 1, (3, mj_claw.genome_dim))
    before = mj_claw.evaluate(g)
    w.reset()
    assert w.d.body_awake[ob] == mujoco.mjtSleepState.mjS_AWAKE
    w.step(int(0.5 / w.sim.time_step))  # the robot holds its initial pose: the object falls asleep
    assert w.d.body_awake[ob] == mujoco.mjtSleepState.mjS_ASLEEP
    codes = w._gcode[w.d.contact.geom[:w.d.ncon]]
    assert not ((codes[:, 0] | codes[:, 1]) == (OBJECT | TABLE)).any()  # no table contact computed ...
    assert w.object_on_table() and w.object_supported()  # ... and still on the table
    assert w.contact_flags()[3]
    w.restore()
    assert (w.d.body_awake[ob] == mujoco.mjtSleepState.mjS_AWAKE)
    after = mj_claw.evaluate(g)
    for name in ("valid", "touched", "t_touch", "b1", "b4", "b5", "lift", "ee_path", "self_collision", "success"):
        np.testing.assert_array_equal(getattr(before, name), getattr(after, name))
