"""Outcome arrays and the eligibility convention (pure numpy)."""

import numpy as np
import pytest

from e2r.outcome import DESCRIPTORS, ELIGIBILITY, ELIGIBILITY_CONVENTIONS, Outcomes, apply_eligibility, canonical_quaternion, eligibility, empty_outcomes


def test_canonical_quaternion_identifies_q_and_minus_q():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(100, 4))
    a, b = canonical_quaternion(q), canonical_quaternion(-q)
    np.testing.assert_allclose(a, b)
    np.testing.assert_allclose(np.linalg.norm(a, axis=1), 1.0)
    assert (a[:, 3] >= 0).all()
    # w == 0: the first non-zero of x, y, z decides
    np.testing.assert_allclose(canonical_quaternion([0.0, -1.0, 0.0, 0.0]), [0.0, 1.0, 0.0, 0.0])
    np.testing.assert_allclose(canonical_quaternion([-0.6, 0.8, 0.0, 0.0]), [0.6, -0.8, 0.0, 0.0])


def test_eligibility_follows_the_authors_e2r_code_by_default():
    # rows: invalid; valid untouched; touching failure; success
    valid = np.array([False, True, True, True])
    touched = np.array([True, False, True, True])
    success = np.array([True, False, False, True])
    el = eligibility(valid, touched, success)
    assert set(el) == set(DESCRIPTORS) == set(ELIGIBILITY)
    assert ELIGIBILITY is ELIGIBILITY_CONVENTIONS["qd_grasp"]
    np.testing.assert_array_equal(el["b1"], [False, True, True, True])
    np.testing.assert_array_equal(el["b2"], [False, False, True, True])
    np.testing.assert_array_equal(el["b3"], [False, False, False, True])
    np.testing.assert_array_equal(el["b4"], [False, True, True, True])
    np.testing.assert_array_equal(el["b5"], [False, False, True, True])
    for name, mask in eligibility(valid, touched, success, "qd_grasp").items():
        np.testing.assert_array_equal(mask, el[name])


def test_morel_convention_is_the_option_and_a_subset_of_the_stored_one():
    valid = np.array([False, True, True, True])
    touched = np.array([True, False, True, True])
    success = np.array([True, False, False, True])
    el = eligibility(valid, touched, success, "morel")
    np.testing.assert_array_equal(el["b1"], [False, True, True, True])
    np.testing.assert_array_equal(el["b2"], [False, False, False, True])
    np.testing.assert_array_equal(el["b3"], [False, False, False, True])
    np.testing.assert_array_equal(el["b4"], [False, False, True, True])
    np.testing.assert_array_equal(el["b5"], [False, False, True, True])
    default = eligibility(valid, touched, success)
    for name in DESCRIPTORS:  # stored rows (default convention) hold every value Morel's needs
        assert not (el[name] & ~default[name]).any()
    with pytest.raises(ValueError, match="unknown eligibility convention 'nsmbs'"):
        eligibility(valid, touched, success, "nsmbs")


def test_apply_eligibility_blanks_ineligible_rows_and_rows_round_trip():
    out = empty_outcomes(3, 10)
    for name, d in DESCRIPTORS.items():
        getattr(out, name)[:] = np.arange(3 * d).reshape(3, d)
    out.valid[:] = [True, True, False]
    out.touched[:] = [True, False, False]
    out.success[:] = [True, False, False]
    apply_eligibility(out)
    assert not np.isnan(out.b3[0]).any() and np.isnan(out.b3[1:]).all()
    assert not np.isnan(out.b4[:2]).any() and np.isnan(out.b4[2]).all()
    assert not np.isnan(out.b1[:2]).any() and np.isnan(out.b1[2]).all()
    both = Outcomes.concatenate([out[0], out[1:]])
    np.testing.assert_array_equal(both.b1, out.b1)
    assert len(both) == 3
    row = out.row(1)
    assert row["b2"] is None and row["b1"] == [3.0, 4.0, 5.0] and row["b4"] == [3.0, 4.0, 5.0]
    assert row["t_touch"] is None


def test_quat_matrix_by_hand():
    """90 degrees about z: x -> y, y -> -x; the identity; and orthonormal for a random unit quaternion."""
    import math

    from e2r.outcome import quat_matrix

    s = math.sqrt(0.5)
    assert np.allclose(quat_matrix([0, 0, s, s]), [[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    assert np.array_equal(quat_matrix([0, 0, 0, 1]), np.eye(3))
    q = np.random.default_rng(0).normal(size=4)
    R = quat_matrix(q / np.linalg.norm(q))
    assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
