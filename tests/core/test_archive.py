"""The stores of the algorithm state: ArrayStore growth and the ragged success archive."""

from __future__ import annotations

from dataclasses import fields

import numpy as np
import pytest

from e2r.core.archive import ArrayStore, SuccessArchive
from e2r.outcome import Outcomes, empty_outcomes


def fake_outcomes(n: int, T: int, rng) -> Outcomes:
    o = empty_outcomes(n, T)
    o.valid[:] = o.success[:] = o.touched[:] = True
    touch = rng.integers(0, T, n)
    o.t_touch[:] = touch
    for name in ("b1", "b2", "b4", "contact_point"):
        getattr(o, name)[:] = rng.normal(size=(n, 3))
    o.b3[:] = o.b5[:] = rng.normal(size=(n, 4))
    for i, t in enumerate(touch):
        o.ee_path[i, : t + 1] = rng.normal(size=(t + 1, 3))
    return o


def same(a: Outcomes, b: Outcomes) -> bool:
    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name), equal_nan=getattr(a, f.name).dtype.kind == "f")
               for f in fields(Outcomes))


def test_array_store_grows_and_round_trips():
    s = ArrayStore()
    for k in range(5):
        s.append({"x": np.full((7, 2), k), "y": np.arange(7)})
    assert len(s) == 35 and s["x"][-1, 0] == 4
    t = ArrayStore()
    t.load_state_dict(s.state_dict())
    assert np.array_equal(t["x"], s["x"])
    with pytest.raises(ValueError, match="same length"):
        s.append({"x": np.zeros((2, 2)), "y": np.zeros(3)})


def test_success_archive_stores_paths_ragged_and_rebuilds_rows():
    rng = np.random.default_rng(0)
    a = SuccessArchive(4)
    parts = [fake_outcomes(n, 30, rng) for n in (3, 0, 5)]
    for g, o in enumerate(parts):
        a.add(rng.uniform(-1, 1, (len(o), 4)), o, np.arange(len(o)) + 10 * g, g)
    full = Outcomes.concatenate(parts)
    assert len(a) == 8 and same(a.outcomes, full)
    flat, off = a.paths()
    assert flat.dtype == np.float32 and off[-1] == len(flat) == int((full.t_touch + 1).sum())
    assert same(a.rows(np.array([6, 1])), full[np.array([6, 1])])
    assert a.descriptor_outcomes.ee_path.shape == (8, 0, 3)
    assert np.array_equal(a.descriptor_outcomes.b2, full.b2)
    b = SuccessArchive(4)
    b.load_state_dict(a.state_dict())
    assert same(b.outcomes, full) and np.array_equal(b.genomes, a.genomes)
    assert np.array_equal(b.generation, np.repeat([0, 2], [3, 5]))


def test_success_archive_reads_padded_checkpoints_of_version_0_1():
    rng = np.random.default_rng(1)
    o = fake_outcomes(4, 20, rng)
    old = ArrayStore()  # the 0.1 layout: every outcome field, ee_path NaN-padded
    old.append({"genome": np.zeros((4, 2)), "rollout_index": np.arange(4), "generation": np.zeros(4, np.int64),
                **{"outcome_" + f.name: getattr(o, f.name) for f in fields(Outcomes)}})
    a = SuccessArchive(2)
    a.load_state_dict(old.state_dict())
    assert same(a.outcomes, o)


def test_success_archive_refuses_inconsistent_state():
    rng = np.random.default_rng(2)
    a = SuccessArchive(2)
    a.add(np.zeros((2, 2)), fake_outcomes(2, 10, rng), np.arange(2), 0)
    state = a.state_dict()
    state["points"]["fields"]["p"] = state["points"]["fields"]["p"][:-1]
    state["points"]["size"] -= 1
    with pytest.raises(ValueError, match="path lengths"):
        SuccessArchive(2).load_state_dict(state)
