"""The genome -> plan mapping (pure numpy, no simulator)."""

import subprocess
import sys

import numpy as np
import pytest

from e2r.physics.controller import WaypointController, controller_for, lagrange_basis
from e2r.errors import GenomeError
from e2r.assets.registry import KUKA_CLAW
from e2r.assets.specs import SimConfig

LO = np.array([-2.0, -1.0, -3.0])
HI = np.array([2.0, 1.0, 1.0])
Q0 = np.array([0.0, 0.5, -1.0])


@pytest.fixture
def ctl() -> WaypointController:
    return WaypointController(LO, HI, Q0, episode_steps=100, closing_steps=10)


def test_genes_map_linearly_onto_joint_limits(ctl):
    g = np.concatenate([np.full(3, -1.0), np.zeros(3), np.full(3, 1.0), [0.0]])
    w = ctl.waypoints(g)
    np.testing.assert_allclose(w[0], LO)
    np.testing.assert_allclose(w[1], (LO + HI) / 2)
    np.testing.assert_allclose(w[2], HI)


def test_reference_passes_through_initial_and_waypoints(ctl):
    rng = np.random.default_rng(0)
    g = rng.uniform(-0.3, 0.3, ctl.genome_dim)
    ref = ctl.reference(g)
    assert ref.shape == (ctl.S + 1, 3)
    np.testing.assert_allclose(ref[0], Q0, atol=1e-12)
    w = ctl.waypoints(g)
    knots = [ctl.S / 3, 2 * ctl.S / 3, ctl.S]
    # knots at fractional steps: evaluate the same polynomial there
    basis = lagrange_basis(np.array([0.0, *knots]), np.array(knots))
    np.testing.assert_allclose(basis @ np.vstack([Q0, w]), w, atol=1e-12)
    np.testing.assert_allclose(ref[-1], np.clip(w[2], LO, HI), atol=1e-12)


def test_reference_is_a_cubic_clipped_to_limits(ctl):
    g = np.concatenate([np.full(3, 1.0), np.full(3, -1.0), np.full(3, 1.0), [0.0]])
    ref = ctl.reference(g)
    assert np.all(ref >= LO) and np.all(ref <= HI)
    # an unclipped joint's 4th finite difference of a cubic vanishes
    g2 = np.zeros(ctl.genome_dim)
    g2[:9] = 0.1
    r2 = ctl.reference(g2)
    assert np.abs(np.diff(r2[:, 0], 4)).max() < 1e-9


def test_plan_freezes_arm_while_closing_then_resumes(ctl):
    g = np.zeros(ctl.genome_dim)
    g[-1] = 0.0  # close at the middle of the trajectory clock
    plan = ctl.plan(g)
    tc, C, T = plan.t_close, ctl.C, ctl.T
    assert tc == round(ctl.S / 2)
    assert plan.arm.shape == (T, 3) and plan.grip.shape == (T,)
    assert np.isnan(plan.arm[tc : tc + C]).all()
    assert not np.isnan(plan.arm[:tc]).any() and not np.isnan(plan.arm[tc + C :]).any()
    ref = ctl.reference(g)
    np.testing.assert_array_equal(plan.arm[:tc], ref[:tc])
    np.testing.assert_array_equal(plan.arm[tc + C :], ref[tc : ctl.S + 1])  # resumes where it stopped
    np.testing.assert_array_equal(plan.arm[-1], ref[-1])  # the episode ends on w3
    assert (plan.grip[:tc] == 0).all() and (plan.grip[tc + C :] == 1).all()
    ramp = plan.grip[tc : tc + C]
    np.testing.assert_allclose(np.diff(ramp), 1.0 / C)  # constant closing speed


@pytest.mark.parametrize("c, expected", [(-1.0, 0), (1.0, None), (5.0, None), (-7.0, 0)])
def test_closure_gene_is_clipped_not_wrapped(ctl, c, expected):
    g = np.zeros(ctl.genome_dim)
    g[-1] = c
    assert ctl.closing_step(g) == (ctl.S if expected is None else expected)


def test_out_of_range_genes_are_clipped(ctl):
    g = np.full((1, ctl.genome_dim), 3.0)
    np.testing.assert_array_equal(ctl.check(g), np.ones((1, ctl.genome_dim)))
    np.testing.assert_array_equal(ctl.waypoints(np.full(ctl.genome_dim, 3.0))[0], HI)


def test_encode_inverts_decode(ctl):
    rng = np.random.default_rng(1)
    w = rng.uniform(LO, HI, (3, 3))
    g = ctl.encode(w, 37)
    np.testing.assert_allclose(ctl.waypoints(g), w, atol=1e-12)
    assert ctl.closing_step(g) == 37


@pytest.mark.parametrize("bad", [np.zeros((2, 5)), np.zeros((2, 10, 1)), np.zeros(4)])
def test_wrong_shape_names_expected_shape(ctl, bad):
    with pytest.raises(GenomeError, match=r"\(n, 10\)"):
        ctl.check(bad)


def test_nan_genome_is_refused(ctl):
    g = np.zeros((3, ctl.genome_dim))
    g[1, 4] = np.nan
    with pytest.raises(GenomeError, match="rows \\[1\\]"):
        ctl.check(g)


def test_kuka_claw_genome_layout():
    ctl = controller_for(KUKA_CLAW, SimConfig())
    assert ctl.genome_dim == 22 == KUKA_CLAW.genome_dim
    assert ctl.T == KUKA_CLAW.episode_steps
    assert ctl.C == round(KUKA_CLAW.closing_s / (SimConfig().time_step * KUKA_CLAW.sim_steps_per_control))


def test_controller_does_not_import_pybullet():
    code = "import e2r, e2r.physics.controller, e2r.outcome, sys; assert 'pybullet' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_primitive_gene_is_appended_after_the_closure_gene():
    ctl = WaypointController(LO, HI, Q0, episode_steps=100, closing_steps=10, n_primitives=7)
    assert ctl.genome_dim == 3 * 3 + 2
    g = np.zeros(ctl.genome_dim)
    g[9] = -1.0  # the closure gene stays at 3 * n_arm
    for p, label in ((-1.0, 0), (-0.7, 1), (0.0, 3), (0.99, 6), (1.0, 6), (5.0, 6)):
        g[10] = p
        assert ctl.primitive(g) == label
        assert ctl.plan(np.clip(g, -1, 1)).t_close == 0
    for label in range(7):
        assert ctl.primitive(ctl.encode(ctl.waypoints(g), 20, primitive=label)) == label
    with pytest.raises(ValueError, match="primitive must be in 0..6"):
        ctl.encode(ctl.waypoints(g), 20)
    with pytest.raises(GenomeError, match=r"\(n, 11\).*\+ 1 primitive gene"):
        ctl.check(np.zeros((1, 10)))
    plain = WaypointController(LO, HI, Q0, episode_steps=100, closing_steps=10)
    assert plain.genome_dim == 10 and plain.primitive(np.zeros(10)) == -1 and plain.plan(np.zeros(10)).primitive == -1


def test_half_way_step_is_the_papers_T_over_2_by_default():
    """b4, b5 are recorded at control step int(T * half_way): T // 2 by default (the paper's T/2);
    qd_grasp's T/4 with half_way = 0.25. kuka_claw: T = 500 -> 250 and 125; T = 7 -> 3 and 1."""
    assert KUKA_CLAW.episode_steps == 500
    assert controller_for(KUKA_CLAW, SimConfig()).half_step == 250
    assert controller_for(KUKA_CLAW, SimConfig(half_way=0.25)).half_step == 125
    small = WaypointController(np.zeros(2), np.ones(2), np.zeros(2), 7, 1)
    assert small.half_step == 3 and WaypointController(np.zeros(2), np.ones(2), np.zeros(2), 7, 1, half_way=0.25).half_step == 1
    with pytest.raises(ValueError, match="half_way"):
        controller_for(KUKA_CLAW, SimConfig(half_way=1.0))
