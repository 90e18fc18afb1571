"""A stored repertoire's genomes reproduce their successes when re-evaluated (real PyBullet)."""

import numpy as np
import pytest

from e2r.core.archive import SuccessArchive
from e2r.runs.repertoire import load_repertoire, save_repertoire

pytestmark = pytest.mark.sim


def test_reevaluating_stored_successes_reproduces_them(claw_task, claw_genomes, tmp_path):
    g = claw_genomes["success"][:3]
    out = claw_task.evaluate(g)
    archive = SuccessArchive(claw_task.genome_dim)
    archive.add(g, out, np.arange(3), np.zeros(3, np.int64))
    save_repertoire(tmp_path, archive, meta={"robot": "kuka_claw", "object": "pb_mug"})
    rep = load_repertoire(tmp_path)
    again = claw_task.evaluate(rep.genome)
    assert again.success.all()
    np.testing.assert_array_equal(again.t_touch, rep.t_touch)
    np.testing.assert_array_equal(again.b1, rep.b1)
    np.testing.assert_array_equal(again.contact_point, rep.contact_point)
    for i, tt in enumerate(rep.t_touch):
        assert rep.path(i).shape == (tt + 1, 3)
        np.testing.assert_allclose(rep.path(i)[-1], rep.b2[i], atol=1e-6)
