"""Every robot x object pair in real PyBullet: the scenes settle, stored grasps succeed (asset folder needed)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from e2r import make_task
from e2r._pybullet import pb
from e2r.assets.registry import get_robot

pytestmark = pytest.mark.sim

ROBOTS = ("kuka_claw", "baxter_2f", "kuka_allegro")
OBJECTS = ("apple", "chips_can", "gelatin_box", "mug", "power_drill", "pb_mug")
PAIRS = [(r, o) for r in ROBOTS for o in OBJECTS]
FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"


def _tilt_deg(q) -> float:
    """Angle (degrees) between the z axis of the rotation ``q`` (x, y, z, w) and the world's."""
    return float(np.degrees(np.arccos(np.clip(np.array(pb.getMatrixFromQuaternion(q))[8], -1.0, 1.0))))


@pytest.mark.parametrize("robot, obj", PAIRS, ids=[f"{r}-{o}" for r, o in PAIRS])
def test_object_rests_still_on_the_table(robot, obj):
    task = make_task(robot, obj)
    try:
        w = task.world
        rest = np.array(w.info.rest_position)
        assert w.info.settle_speed < w.sim.rest_speed
        assert pb.getContactPoints(w.obj, w.table, physicsClientId=w.cid)
        # it stands as spawned (upright, its frame's z up): it did not tip over while settling
        local = pb.getDynamicsInfo(w.obj, -1, physicsClientId=w.cid)[3:5]
        link_orn = pb.multiplyTransforms([0, 0, 0], w.info.rest_orientation, *pb.invertTransform(*local))[1]
        assert _tilt_deg(link_orn) < 2.0
        # one more second from the saved state with the robot idle: it moves less than 2 mm
        w.reset()
        for _ in range(240):
            pb.stepSimulation(physicsClientId=w.cid)
        pos = np.array(pb.getBasePositionAndOrientation(w.obj, physicsClientId=w.cid)[0])
        assert np.linalg.norm(pos - rest) < 2e-3
        # the robot starts away from the object: the gripper not above it (Baxter's untuck pose is
        # the closest, 16-20 cm to the side), higher than its top, touching nothing
        ee = np.array(pb.getLinkState(w.robot, w.robot_spec.ee_link, computeForwardKinematics=1,
                                      physicsClientId=w.cid)[4])
        top = pb.getAABB(w.obj, -1, physicsClientId=w.cid)[1][2]
        assert np.linalg.norm(ee[:2] - rest[:2]) > 0.15 and ee[2] > top + 0.02
        assert not pb.getContactPoints(w.robot, w.obj, physicsClientId=w.cid)
        assert not w._self_collision()
    finally:
        task.close()


def _stored(robot: str) -> dict[str, np.ndarray]:
    with np.load(FIXTURES / f"{robot}_grasps.npz") as d:
        return {k: d[k] for k in d.files}


GRASPS = [("kuka_claw", "mug"), ("kuka_claw", "power_drill"), ("kuka_claw", "chips_can"),
          ("baxter_2f", "gelatin_box"), ("baxter_2f", "mug"), ("baxter_2f", "pb_mug"),
          ("kuka_allegro", "apple"), ("kuka_allegro", "mug"), ("kuka_allegro", "pb_mug")]


@pytest.mark.parametrize("robot, obj", GRASPS, ids=[f"{r}-{o}" for r, o in GRASPS])
def test_stored_grasp_succeeds(robot, obj):
    """A scripted grasp (tests/fixtures/make_fixtures.py grasps) replays as stored."""
    d = _stored(robot)
    g = d[f"{obj}_success"][:1]
    task = make_task(robot, obj)
    try:
        out = task.evaluate(g)
        assert out.success.all() and out.valid.all() and out.touched.all()
        np.testing.assert_array_equal(out.t_touch, d[f"{obj}_t_touch"][:1])
        np.testing.assert_allclose(out.b1, d[f"{obj}_b1"][:1], atol=1e-4)
        assert (out.lift >= task.robot.success.lift_height).all()
        for name in ("b1", "b2", "b3", "b4", "b5"):
            assert not np.isnan(getattr(out, name)).any()
    finally:
        task.close()


def test_every_pair_has_stored_grasps():
    """18 / 18 pairs; the claw + chips_can only with make_fixtures.py's wide grid (the first grid's
    centred pinches knock the 24 cm can over)."""
    for robot in ROBOTS:
        d = _stored(robot)
        for obj in OBJECTS:
            if (robot, obj) == ("kuka_claw", "pb_mug"):
                continue  # kuka_claw_pb_mug.npz
            assert len(d[f"{obj}_success"]) >= 1, (robot, obj)
            assert d[f"{obj}_success"].shape[1] == 22


def test_baxter_stands_on_the_floor_and_loads_the_slot_of_the_object():
    task = make_task("baxter_2f", "mug")
    try:
        w = task.world
        # base_frame = "link": the torso frame is where the spec puts it (the inertial frame is offset)
        pos, orn = pb.getBasePositionAndOrientation(w.robot, physicsClientId=w.cid)
        local = pb.getDynamicsInfo(w.robot, -1, physicsClientId=w.cid)[3:5]
        link_pos, _ = pb.multiplyTransforms(pos, orn, *pb.invertTransform(*local))
        np.testing.assert_allclose(link_pos, task.robot.base_position, atol=1e-9)
        lo, _ = pb.getAABB(w.robot, -1, physicsClientId=w.cid)
        assert abs(lo[2] - task.robot.scene.floor_z) < 0.01  # the pedestal reaches the floor
        # slot 1: the closed fingers touch (0 mm gap); measured on the finger pads' collision boxes
        for j, q in zip(task.robot.gripper_joints, task.robot.gripper_closed):
            pb.resetJointState(w.robot, j, q, physicsClientId=w.cid)
        pb.performCollisionDetection(physicsClientId=w.cid)
        gap = min(cp[8] for cp in pb.getClosestPoints(w.robot, w.robot, 0.05, 7, 8, physicsClientId=w.cid))
        assert gap < 2e-3
    finally:
        task.close()


def test_allegro_primitive_keeps_the_discarded_fingers_open():
    spec = dataclasses.replace(get_robot("kuka_allegro"), use_grasp_primitive=True)
    task = make_task(spec, "apple")
    try:
        ctl, w = task.controller, task.world
        assert task.genome_dim == 23
        g = np.zeros((1, 23))
        g[0, 21] = -1.0  # close at the very start, far from the object
        g[0, 22] = -1.0  # primitive 0: index + thumb pinch, middle and ring stay open
        assert ctl.primitive(g[0]) == 0
        out = task.evaluate(g)
        assert out.valid[0] and not out.touched[0]
        q = {j: pb.getJointState(w.robot, j, physicsClientId=w.cid)[0] for j in spec.gripper_joints}
        closed = dict(zip(spec.gripper_joints, spec.gripper_closed))
        opened = dict(zip(spec.gripper_joints, spec.gripper_open))
        for j in (10, 11, 12, 26, 27):  # index and thumb flexed
            assert abs(q[j] - closed[j]) < 0.1, j
        for j in (15, 16, 17, 20, 21, 22):  # middle and ring open
            assert abs(q[j] - opened[j]) < 0.1, j
    finally:
        task.close()
