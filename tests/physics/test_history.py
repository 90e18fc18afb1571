"""A rollout's outcome depends only on its genome, not on the rollouts the world ran before.

This is what makes a resumed run (whose fresh workers have another history) equal the
uninterrupted one. The sequence below is E2R seed 0's generation 1 on kuka_claw + pb_mug, where a
single ``restoreState`` pass let the rollouts 0-12 move the untouched mug of rollout 13 by ~1e-7 m
(the divergence of issue 13)."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from e2r import make_task
from e2r.algorithms import E2R
from e2r.outcome import empty_outcomes

pytestmark = pytest.mark.sim


def _generation_1() -> np.ndarray:
    algo = E2R(22, seed=0)
    g0 = algo.ask()
    algo.tell(g0, empty_outcomes(len(g0), 4))  # the offspring do not depend on the outcomes before a success
    return algo.ask()


def _same_row(a, i: int, b, j: int) -> list[str]:
    bad = []
    for f in fields(a):
        x, y = np.asarray(getattr(a, f.name)[i]), np.asarray(getattr(b, f.name)[j])
        same = np.array_equal(x, y, equal_nan=True) if x.dtype.kind == "f" else np.array_equal(x, y)
        if not same:
            bad.append(f.name)
    return bad


def test_outcome_does_not_depend_on_the_worlds_history():
    g1 = _generation_1()
    after_history = make_task("kuka_claw", "pb_mug")
    fresh = make_task("kuka_claw", "pb_mug")
    try:
        hist = after_history.evaluate(g1[:14])  # rollouts 0..12, then 13
        alone = fresh.evaluate(g1[13:14])
        assert _same_row(hist, 13, alone, 0) == []
        again = after_history.evaluate(g1[13:14])  # and once more after all that
        assert _same_row(again, 0, alone, 0) == []
    finally:
        after_history.close()
        fresh.close()
