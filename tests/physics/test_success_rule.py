"""Every condition of the success test (:meth:`PhysicsWorld.held`, checked at T and after the hold),
pinned on both backends by constructed cases: a stored Baxter grasp of the gelatin box succeeds,
and each case below breaks exactly one condition of it. Each test names the line of the rule whose
deletion makes it fail."""

import dataclasses
import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from e2r import E2RError, make_task
from e2r.assets.specs import resolve_model
from e2r.physics.base import SUCCESS_RULE, hand_links
from e2r.runs.rundir import check_same_system, recorded_task

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
BACKENDS = ("pybullet", "mujoco")


def _grasp(backend: str, obj: str = "gelatin_box", i: int = 0) -> np.ndarray:
    suffix = "_mujoco" if backend == "mujoco" else ""
    with np.load(FIXTURES / f"baxter_2f_grasps{suffix}.npz") as d:
        return d[f"{obj}_success"][i]


@pytest.fixture(scope="module", params=BACKENDS)
def baxter(request):
    task = make_task("baxter_2f", "gelatin_box", backend=request.param)
    yield task
    task.close()


def _lift_object(world, dz: float) -> None:
    """Move the object ``dz`` m up, by hand (test-only: the backends' own state setters)."""
    if world.backend == "pybullet":
        from e2r._pybullet import pb

        pos, orn = pb.getBasePositionAndOrientation(world.obj, physicsClientId=world.cid)
        pb.resetBasePositionAndOrientation(world.obj, (pos[0], pos[1], pos[2] + dz), orn, physicsClientId=world.cid)
    else:
        import mujoco

        world.d.qpos[world._obj_qadr + 2] += dz
        mujoco.mj_forward(world.m, world.d)


# ----------------------------------------------------------------------------------------------
# the hand
def test_hand_links_of_a_hand_made_tree():
    # base -1 -> 0 -> 1 -> 2 (last arm joint) -> 3, 4; 4 -> 5; and 6 hangs off the base (a pedestal camera)
    parents = {0: -1, 1: 0, 2: 1, 3: 2, 4: 2, 5: 4, 6: -1}
    assert hand_links(parents, 2) == {2, 3, 4, 5}
    assert hand_links(parents, 2, extra=(6,)) == {2, 3, 4, 5, 6}
    assert hand_links(parents, 5) == {5}


def _urdf_descendants(urdf: Path, joint: str) -> set[str]:
    """Link names that move with ``joint``'s child, read from the URDF's joint table (independently
    of PyBullet and of e2r's backends)."""
    root = ET.parse(urdf).getroot()
    child_of = {j.get("name"): j.find("child").get("link") for j in root.iter("joint")}
    children: dict[str, list[str]] = {}
    for j in root.iter("joint"):
        children.setdefault(j.find("parent").get("link"), []).append(j.find("child").get("link"))
    out, todo = set(), [child_of[joint]]
    while todo:
        link = todo.pop()
        out.add(link)
        todo += children.get(link, [])
    return out


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_hand_is_what_moves_with_the_last_arm_joint(backend):
    from e2r._pybullet import pb

    task = make_task("baxter_2f", "gelatin_box", backend=backend)
    try:
        w = task.world
        urdf = resolve_model(task.robot.root, task.robot.model)
        expected = _urdf_descendants(urdf, "left_w2")
        assert expected == {"left_wrist", "l_gripper_r_finger", "l_gripper_l_finger", "left_gripper"}  # by hand
        # link index -> name, read with PyBullet from the same URDF
        cid = pb.connect(pb.DIRECT)
        try:
            body = pb.loadURDF(str(urdf), physicsClientId=cid)
            names = {j: pb.getJointInfo(body, j, physicsClientId=cid)[12].decode()
                     for j in range(pb.getNumJoints(body, physicsClientId=cid))}
        finally:
            pb.disconnect(cid)
        assert {names[j] for j in w.hand} == expected
    finally:
        task.close()


# ----------------------------------------------------------------------------------------------
# the conditions, one case each
def test_a_grasp_held_by_the_hand_succeeds_and_its_contacts_carry_its_weight(baxter):
    """The positive case; and the contact forces of a still, held object sum to its weight
    (Newton's first law: an independent check of the backends' contact read-outs)."""
    w = baxter.world
    out = w.rollout_one(_grasp(w.backend))
    assert out.success[0]
    links, _, force = w.object_contacts()
    assert set(links.tolist()) <= w.hand and set(links.tolist()) & set(w.robot_spec.touch_links)
    weight = w.object_dynamics()[0] * 9.81
    assert force.sum(axis=0) / weight == pytest.approx([0.0, 0.0, 1.0], abs=0.05)


def test_not_lifted_by_the_lift_height_is_no_success(baxter):
    """Kills the deletion of ``not self.lifted()`` in ``held``."""
    w = baxter.world
    g = _grasp(w.backend)
    lift = float(w.rollout_one(g).lift[0])
    assert lift > 0.02
    spec = w.robot_spec
    try:
        w.robot_spec = dataclasses.replace(spec, success=dataclasses.replace(spec.success, lift_height=lift + 0.01))
        assert not w.rollout_one(g).success[0]
        w.robot_spec = dataclasses.replace(spec, success=dataclasses.replace(spec.success, lift_height=lift - 0.01))
        assert w.rollout_one(g).success[0]
    finally:
        w.robot_spec = spec


def test_lifted_then_dropped_during_the_hold_is_no_success(baxter):
    """The gripper opens at the start of the hold: held at T, dropped after. Kills the deletion of
    the re-check after the hold (``success = self.held()`` in ``_rollout``)."""
    w = baxter.world
    T = w.controller.T
    at_T = {}

    def open_at_hold(t: int) -> None:
        if t == T - 1:
            at_T["held"] = w.held()
        if t == T:
            w.set_gripper_targets(w.gripper_targets(0.0))

    out = w.rollout_one(_grasp(w.backend), on_step=open_at_hold)
    assert at_T["held"] and out.lift[0] > 0.02
    assert not out.success[0]
    assert w.object_supported()  # it fell back onto the table


def test_not_resting_on_the_table_at_closing_is_no_success(baxter):
    """The object is lifted 3 cm by hand two control steps before the gripper closes, so it is in
    the air when closing starts, and falls back before the fingers reach it. Kills the deletion of
    ``resting_at_close`` from the success test."""
    w = baxter.world
    g = _grasp(w.backend)
    t_close = int(w.controller.plan(w.controller.check(g)[0]).t_close)
    seen = {}

    def lift_before_closing(t: int) -> None:
        if t == t_close - 2:
            _lift_object(w, 0.03)
        if t == t_close - 1:
            seen["on_table"] = w.object_on_table()

    out = w.rollout_one(g, on_step=lift_before_closing)
    assert seen["on_table"] is False
    assert out.touched[0] and not out.success[0]


def test_an_object_touching_a_link_outside_the_hand_is_no_success(baxter):
    """A world set up by hand: finger 7 counted as an arm link (as the pedestal or an arm link would
    be). The grasp touches it, so it is not held by the hand alone. Kills the deletion of
    ``links <= self.hand`` in ``held``."""
    w = baxter.world
    g = _grasp(w.backend)
    hand = w.hand
    try:
        w.hand = hand - {7}
        assert not w.rollout_one(g).success[0]
    finally:
        w.hand = hand
    assert w.rollout_one(g).success[0]


def test_held_by_hand_links_none_of_them_a_touch_link_is_no_success(baxter):
    """Touched at first by the fingers; at T the touch links are redefined (by hand) to a link that
    does not touch the object. Kills the deletion of ``not links.isdisjoint(touch_links)``."""
    w = baxter.world
    T = w.controller.T
    spec = w.robot_spec

    def no_touch_link(t: int) -> None:
        if t == T - 1:
            w.robot_spec = dataclasses.replace(spec, touch_links=(9,))

    try:
        out = w.rollout_one(_grasp(w.backend), on_step=no_touch_link)
    finally:
        w.robot_spec = spec
    assert out.touched[0] and out.lift[0] > 0.02
    assert not out.success[0]


def test_a_pack_can_add_hand_links():
    from e2r.assets.registry import get_robot

    spec = get_robot("baxter_2f")
    added = dataclasses.replace(spec, success=dataclasses.replace(spec.success, hand_links=(5,)))
    task = make_task(added, "gelatin_box")
    try:
        assert task.world.hand == {5, 6, 7, 8, 9}
    finally:
        task.close()


# ----------------------------------------------------------------------------------------------
# the revision
def test_the_success_rule_revision_is_recorded_and_never_mixed(tmp_path):
    task = make_task("kuka_claw", "pb_mug")
    described = task.describe()
    assert described["success_rule"] == SUCCESS_RULE == 2
    (tmp_path / "config.json").write_text(json.dumps({"run": {}, "task": described}))
    check_same_system(tmp_path, recorded_task(tmp_path), task.describe(), "start a new run in another DIR")
    del described["success_rule"]  # a run made before the field existed was judged by rule 1
    (tmp_path / "config.json").write_text(json.dumps({"run": {}, "task": described}))
    with pytest.raises(E2RError, match="success rule 1 and this e2r judges by rule 2"):
        check_same_system(tmp_path, recorded_task(tmp_path), task.describe(), "start a new run in another DIR")



def test_held_but_also_resting_on_the_table_is_no_success(baxter):
    """A world set up by hand: any height counts as lifted, the hold lasts 4 s, and during it the
    arm goes back to where it was when the gripper closed, so that the object, still in the
    closed hand, rests on the table again. Kills the deletion of ``self.object_supported()`` from
    ``held``."""
    w = baxter.world
    T = w.controller.T
    g = _grasp(w.backend)
    t_close = int(w.controller.plan(w.controller.check(g)[0]).t_close)
    seen = {}

    def back_down(t: int) -> None:
        if t == t_close:
            seen["q_close"] = w.arm_positions().copy()
        if t == T - 1:
            seen["held_at_T"] = w.held()
        if t == T:
            w.set_arm_targets(seen["q_close"])

    spec, hold = w.robot_spec, w._hold_steps
    try:
        w.robot_spec = dataclasses.replace(spec, success=dataclasses.replace(spec.success, lift_height=-1.0))
        w._hold_steps = int(round(4.0 / w.sim.time_step))
        out = w.rollout_one(g, on_step=back_down)
        links = w.object_robot_links()
        supported = w.object_supported()
    finally:
        w.robot_spec, w._hold_steps = spec, hold
    assert seen["held_at_T"] and supported and links and links <= w.hand  # in the hand, and on the table
    assert not out.success[0]


def test_a_campaign_refuses_a_kept_run_of_another_success_rule(tmp_path):
    from e2r.runs.campaign import _check_system

    described = make_task("kuka_claw", "pb_mug").describe()
    described["success_rule"] = 1
    (tmp_path / "config.json").write_text(json.dumps({"run": {}, "task": described}))
    with pytest.raises(E2RError, match="success rule 1 .* would mix two definitions of success; use another --out"):
        _check_system(tmp_path, "kuka_claw", "pb_mug", "pybullet", {})


@pytest.mark.parametrize("backend", BACKENDS)
def test_self_collision_links_name_the_pairs_that_stopped_the_rollout(backend):
    """The stored self-colliding kuka_claw genomes (tests/fixtures/kuka_claw_pb_mug.npz): each
    rollout that stops as a self-collision names at least one link pair (a < b);
    a rollout that does not stop names none."""
    with np.load(FIXTURES / "kuka_claw_pb_mug.npz") as d:
        colliding, clean = d["self_collision"], d["success"][:1]
    task = make_task("kuka_claw", "pb_mug", backend=backend)
    try:
        w = task.world
        stopped = 0
        for g in colliding:
            out = w.rollout_one(g)
            if out.self_collision[0]:
                stopped += 1
                pairs = w.self_collision_links()
                assert pairs and all(a < b for a, b in pairs), pairs
        assert stopped >= 1
        assert not w.rollout_one(clean[0]).self_collision[0] and w.self_collision_links() == []
    finally:
        task.close()
